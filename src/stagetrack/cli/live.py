"""Live commands: ``serve`` (the tracking service), ``replay`` (a recorded trial into it) and ``state`` (ask it)."""

from __future__ import annotations

import json
import logging
import signal
import socket
import threading
import time
from pathlib import Path
from typing import Annotated, Optional

import typer

from stagetrack.cli.common import console, csv_list, reports_data_errors

ConnectOption = Annotated[Optional[str], typer.Option("--connect", help="comma-separated Zenoh endpoints of peers or a router, e.g. tcp/127.0.0.1:7447")]
ListenOption = Annotated[Optional[str], typer.Option("--listen", help="comma-separated Zenoh endpoints to listen on")]
ModeOption = Annotated[Optional[str], typer.Option("--mode", help="Zenoh mode: peer (default, brokerless), client or router")]
ScoutingOption = Annotated[Optional[bool], typer.Option("--scouting/--no-scouting", help="multicast scouting for peers (default on)")]
MethodOption = Annotated[Optional[str], typer.Option("--method", help="tracker method (default baseline-prob)")]
TaskOption = Annotated[Optional[str], typer.Option("--task", help="built-in task or task file (default: the fitted file's)")]
FittedOption = Annotated[Optional[Path], typer.Option("--fitted", help="fitted step durations (JSON, e.g. a run folder's fitted/*.json)")]
ModelOption = Annotated[Optional[Path], typer.Option("--model", help="saved tracker, e.g. a network's .pt")]
TrainDataOption = Annotated[Optional[Path], typer.Option("--train-data", help="data folder to fit the tracker on at start-up")]
DashboardOption = Annotated[Optional[str], typer.Option("--dashboard", help="serve the web dashboard at HOST:PORT, e.g. 127.0.0.1:8000")]
VerboseOption = Annotated[bool, typer.Option("--verbose", "-v", help="log every start-up step")]


def _zenoh(connect: Optional[str], listen: Optional[str], mode: Optional[str], scouting: Optional[bool]) -> dict:
    return {"connect": csv_list(connect), "listen": csv_list(listen), "mode": mode, "scouting": scouting}


def _tracker(method, task, fitted, model, train_data, exclude=None) -> dict:
    return {"method": method, "task": task, "fitted": fitted, "model": model, "train_data": train_data, "exclude": exclude}


def _logging(verbose: bool) -> None:
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING, format="%(asctime)s %(levelname)s %(name)s: %(message)s")


@reports_data_errors
def serve(
    config: Annotated[Optional[Path], typer.Option("--config", help="YAML file of service options and stations")] = None,
    stations: Annotated[Optional[str], typer.Option("--stations", help="comma-separated station names")] = None,
    method: MethodOption = None,
    task: TaskOption = None,
    fitted: FittedOption = None,
    model: ModelOption = None,
    train_data: TrainDataOption = None,
    select: Annotated[Optional[str], typer.Option("--select", help="serve only stations matching this key expression chunk, e.g. 'line_a$*'")] = None,
    publish: Annotated[Optional[str], typer.Option("--publish", help="'change' (default): on a change of step; 'frame': after every frame")] = None,
    rate: Annotated[Optional[float], typer.Option("--rate", help="publish every station's state at this rate too (Hz, default 2)")] = None,
    stale_after: Annotated[Optional[float], typer.Option("--stale-after", help="seconds of silence before a station is stale (default 2)")] = None,
    state_dir: Annotated[Optional[Path], typer.Option("--state-dir", help="folder of per-station snapshots: resume from them")] = None,
    dashboard: DashboardOption = None,
    ros: Annotated[Optional[bool], typer.Option("--ros/--no-ros", help="also publish /<station>/assembly_state on ROS 2")] = None,
    connect: ConnectOption = None,
    listen: ListenOption = None,
    mode: ModeOption = None,
    scouting: ScoutingOption = None,
    duration: Annotated[Optional[float], typer.Option("--duration", help="stop by itself after this many seconds")] = None,
    verbose: VerboseOption = False,
) -> None:
    """Track the stations' assembly steps live: observations in over Zenoh, states out (stop with Ctrl-C)."""
    from stagetrack.live.config import load_serve_config
    from stagetrack.live.service import Service

    _logging(verbose)
    settings = load_serve_config(
        config,
        stations=[{"name": n} for n in csv_list(stations)] if stations else None,
        tracker=_tracker(method, task, fitted, model, train_data),
        zenoh=_zenoh(connect, listen, mode, scouting),
        select=select, publish=publish, rate_hz=rate, stale_after_s=stale_after, state_dir=state_dir,
        dashboard=dashboard, ros=ros,
    )
    service = Service(settings)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    with service:
        console.print(f"serving {len(service.stations)} stations as {service.service_id}"
                      + (f"; dashboard http://{settings.dashboard}/" if settings.dashboard else ""), highlight=False)
        wait_for_stop(stop, duration)
    console.print(f"stopped: {json.dumps(service.stats()['counts'])}", highlight=False)


#: How often the waiting main thread wakes up. A signal that one of Zenoh's own threads receives
#: is only handled once the main thread runs Python again, and a wait without a timeout never
#: returns to Python: the service then ignored SIGTERM.
SIGNAL_CHECK_S = 0.2


def wait_for_stop(stop: threading.Event, duration: float | None = None) -> None:
    """Return once ``stop`` is set or ``duration`` seconds (None: no limit) have passed, handling signals meanwhile."""
    end = None if duration is None else time.monotonic() + duration
    while not stop.is_set():
        left = SIGNAL_CHECK_S if end is None else min(SIGNAL_CHECK_S, end - time.monotonic())
        if left <= 0:
            return
        stop.wait(left)


@reports_data_errors
def replay(
    station: Annotated[str, typer.Option("--station", help="station to publish to")] = "station_1",
    data: Annotated[Optional[Path], typer.Option("--data", help="data folder of the real trial")] = None,
    trial: Annotated[Optional[str], typer.Option("--trial", help="real trial name, e.g. Lack_TV_Bench/0007_oak_floor_01_01_2019_08_14_17_17")] = None,
    predictions: Annotated[Optional[str], typer.Option("--predictions", help="recognizer whose outputs to replay (default stgcn)")] = None,
    soft: Annotated[bool, typer.Option("--soft/--top1", help="replay probability vectors instead of top-1")] = False,
    noise: Annotated[Optional[float], typer.Option("--noise", help="simulated input at this noise level instead of a recognizer's")] = None,
    synthetic: Annotated[Optional[str], typer.Option("--synthetic", help="replay a synthetic trial of this built-in task")] = None,
    seed: Annotated[int, typer.Option("--seed", help="seed of the synthetic trial")] = 0,
    speed: Annotated[float, typer.Option("--speed", help="× real time; 0: as fast as possible")] = 1.0,
    with_service: Annotated[bool, typer.Option("--serve", help="also run the service in this process (the whole loop in one command)")] = False,
    method: MethodOption = None,
    fitted: FittedOption = None,
    model: ModelOption = None,
    dashboard: DashboardOption = None,
    linger: Annotated[float, typer.Option("--linger", help="with --serve: seconds to keep serving after the replay")] = 0.0,
    connect: ConnectOption = None,
    listen: ListenOption = None,
    mode: ModeOption = None,
    scouting: ScoutingOption = None,
    verbose: VerboseOption = False,
) -> None:
    """Play a recorded trial (a real IKEA ASM video's recognizer output, or a synthetic trial) into the service."""
    import zenoh

    from stagetrack.live.config import ZenohSettings
    from stagetrack.live.replay import recorded_trial, replay as play, synthetic_recording

    _logging(verbose)
    if synthetic is not None:
        recording = synthetic_recording(synthetic, seed, 0.1 if noise is None else noise)
    elif data is not None and trial is not None:
        recording = recorded_trial(data, trial, predictions, soft, noise)
    else:
        raise typer.BadParameter("give --data and --trial (a real trial) or --synthetic TASK")
    network = _zenoh(connect, listen, mode, scouting)
    service = None
    if with_service:
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        service = _demo_service(station, recording, data, method, fitted, model, dashboard, endpoint).start()
        network = {"connect": [endpoint], "scouting": False, "mode": "peer"}
        if dashboard:
            console.print(f"dashboard: http://{dashboard}/", highlight=False)
    settings = ZenohSettings.model_validate({k: v for k, v in network.items() if v is not None})
    console.print(f"replaying {recording.trial.name} ({recording.source}, {len(recording.observations)} frames "
                  f"at {recording.trial.fps:g} fps × {speed:g}) to station {station}", highlight=False)
    with zenoh.open(settings.zenoh_config()) as session:
        subscriber = session.declare_subscriber(f"stagetrack/{station}/state", _print_state)
        sent = play(session, station, recording, speed)
        time.sleep(max(linger, 0.5) if service else 0.5)
        subscriber.undeclare()
    if service is not None:
        service.stop()
    console.print(f"sent {sent} frames", highlight=False)


def _demo_service(station, recording, data, method, fitted, model, dashboard, endpoint):
    """A service for the one station of a replay, with a tracker that never saw the replayed trial."""
    from stagetrack.live.config import ServeConfig
    from stagetrack.live.service import Service

    tracker = _tracker(method or "baseline-prob", recording.trial.task.name, fitted, model, None)
    trackers = None
    if fitted is None and model is None and recording.trial.name.startswith("synthetic/"):
        trackers = {station: _synthetic_fit(tracker["method"], recording)}
    elif fitted is None:
        tracker |= {"train_data": data, "exclude": [recording.trial.name]}
    config = ServeConfig.model_validate({
        "stations": [{"name": station}],
        "tracker": None if trackers else {k: v for k, v in tracker.items() if v is not None},
        "zenoh": {"listen": [endpoint], "scouting": False},
        "dashboard": dashboard,
    })
    return Service(config, trackers)


def _synthetic_fit(method: str, recording):
    """The tracker fitted on other synthetic trials of the task (another seed), never on the replayed one."""
    from stagetrack.datasets.synthetic import builtin_profiles, synthetic_trials
    from stagetrack.durations import fit_durations
    from stagetrack.live.loading import fitted_tracker

    task = recording.trial.task
    train = synthetic_trials(builtin_profiles()[task.name], 20, seed=1_000)
    return fitted_tracker(method, fit_durations(task, train), train)


def _print_state(sample) -> None:
    from stagetrack.live.schema import parse_state

    state = parse_state(sample.payload.to_bytes(), str(sample.key_expr))
    if state.reason in ("change", "final", "stale", "resume"):
        confidence = "" if state.confidence is None else f"  confidence {state.confidence:.2f}"
        left = "" if state.step_remaining_s is None else f"  {state.step_remaining_s:.1f} s left in step"
        console.print(f"frame {state.frame}: step {state.step_name}{confidence}{left} [{state.reason}]", highlight=False, markup=False)


@reports_data_errors
def state(
    stations: Annotated[Optional[str], typer.Argument(help="comma-separated stations (default: every served station)")] = None,
    stats: Annotated[bool, typer.Option("--stats", help="print every service's counters instead")] = False,
    timeout: Annotated[float, typer.Option("--timeout", help="seconds to wait for answers")] = 2.0,
    connect: ConnectOption = None,
    mode: ModeOption = None,
    scouting: ScoutingOption = None,
) -> None:
    """Ask the services for the current state of stations (one JSON line each)."""
    import zenoh

    from stagetrack.live.config import ZenohSettings
    from stagetrack.live.schema import parse_state, state_key

    network = {k: v for k, v in _zenoh(connect, None, mode, scouting).items() if v is not None}
    keys = [state_key(s) for s in csv_list(stations)] if stations else [state_key("*")]
    if stats:
        keys = ["stagetrack/@stats/*"]
    with zenoh.open(ZenohSettings.model_validate(network).zenoh_config()) as session:
        time.sleep(0.3)  # let the peers discover each other
        for key in keys:
            for reply in session.get(key, target=zenoh.QueryTarget.ALL, timeout=timeout):
                if reply.ok is not None:
                    payload = reply.ok.payload.to_bytes()
                    print(payload.decode() if stats else parse_state(payload, key).model_dump_json())


def free_port() -> int:
    """A TCP port on the loopback interface that is free now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
