"""Live commands: ``serve`` (the tracking service), ``replay`` (a recorded trial into it) and ``state`` (ask it)."""

from __future__ import annotations

import contextlib
import json
import logging
import math
import re
import signal
import socket
import threading
import time
from pathlib import Path
from typing import Annotated, Any, Callable, Optional

import typer
from pydantic import BaseModel, ValidationError

from stagetrack.cli.common import checked_by, csv_list, existing_folder, note, reports_data_errors
from stagetrack.errors import DataError
from stagetrack.live.config import ServeConfig, TrackerSpec, ZenohSettings, endpoint_port
from stagetrack.live.replay import DEFAULT_RECOGNIZER, SYNTHETIC_NOISE, synthetic_profile
from stagetrack.live.schema import STATION_PATTERN, state_key, station_of


def _default(model: type[BaseModel], field: str) -> str:
    """How the default of a live configuration field reads in ``--help``."""
    return str(model.model_fields[field].default)


def _flag_default(model: type[BaseModel], field: str, flag: str) -> str:
    """The ``--flag/--no-flag`` that a boolean configuration field defaults to, as bench's ``--top1``."""
    return f"--{flag}" if model.model_fields[field].default else f"--no-{flag}"


#: What a station name is (:data:`~stagetrack.live.schema.STATION_PATTERN`), for error messages.
STATION_RULE = "a letter, then letters, digits or underscores"


def station_name(value: Optional[str]) -> Optional[str]:
    """Typer callback: the value, if it is a station name (None passes)."""
    if value is not None and not re.fullmatch(STATION_PATTERN, value):
        raise typer.BadParameter(f"must be a station name: {STATION_RULE} (got {value!r})")
    return value


def station_names(value: Optional[str]) -> Optional[str]:
    """Typer callback: the value, if each of its comma-separated items is a station name (None passes)."""
    bad = [name for name in csv_list(value) or () if not re.fullmatch(STATION_PATTERN, name)]
    if bad:
        raise typer.BadParameter(f"not station names ({STATION_RULE}): {', '.join(map(repr, bad))}")
    return value


def non_negative(value: Optional[float]) -> Optional[float]:
    """Typer callback: the value, if it is a finite number ≥ 0 (None passes)."""
    if value is not None and not (math.isfinite(value) and value >= 0):
        raise typer.BadParameter(f"must be a finite number ≥ 0 (got {value:g})")
    return value


def noise_level(value: Optional[float]) -> Optional[float]:
    """Typer callback: the value, if it is a noise level in [0, 1] (None passes)."""
    if value is not None and not 0.0 <= value <= 1.0:
        raise typer.BadParameter(f"must be a noise level in [0, 1] (got {value:g})")
    return value


def _method(value: str) -> tuple[str, dict]:
    """The tracker method ``value`` names, and its parameters (the trackers are imported when a command runs)."""
    from stagetrack.trackers import parse_method

    return parse_method(value)


def accepted_by(model: type[BaseModel], field: str, parse: Callable[[Any], Any] = lambda v: v) -> Callable:
    """Typer callback: the value, if ``model``'s ``field`` accepts it (``parse``d first; None passes).

    The flag is checked by its configuration field's own rules, so that its error names the flag
    and not the field.
    """

    def check(value):
        if value is not None:
            try:
                model.model_validate({field: parse(value)})
            except ValidationError as error:
                # The other fields' errors (a ServeConfig without stations) are not this flag's.
                problem = next((e for e in error.errors() if e["loc"][:1] == (field,)), None)
                if problem is not None:
                    shown = f"{value:g}" if isinstance(value, float) else repr(value)
                    raise typer.BadParameter(f"{problem['msg'].removeprefix('Value error, ')} (got {shown})") from None
        return value

    return check


ConnectOption = Annotated[Optional[str], typer.Option(
    "--connect", help="comma-separated Zenoh endpoints of peers or a router, e.g. tcp/127.0.0.1:7447",
    show_default="none: peers found by scouting", callback=accepted_by(ZenohSettings, "connect", csv_list))]
ListenOption = Annotated[Optional[str], typer.Option(
    "--listen", help="comma-separated Zenoh endpoints to listen on", show_default="Zenoh's; with --serve a free loopback port",
    callback=accepted_by(ZenohSettings, "listen", csv_list))]
ModeOption = Annotated[Optional[str], typer.Option(
    "--mode", help="Zenoh mode: peer (brokerless), client or router", show_default=_default(ZenohSettings, "mode"),
    callback=accepted_by(ZenohSettings, "mode"))]
ScoutingOption = Annotated[Optional[bool], typer.Option(
    "--scouting/--no-scouting", help="multicast scouting for peers", show_default=_flag_default(ZenohSettings, "scouting", "scouting"))]
MethodOption = Annotated[Optional[str], typer.Option(
    "--method", help="tracker method", show_default=_default(TrackerSpec, "method"), callback=checked_by(_method))]
TaskOption = Annotated[Optional[str], typer.Option(
    "--task", help="built-in task or task file", show_default="the fitted file's")]
FittedOption = Annotated[Optional[Path], typer.Option(
    "--fitted", help="fitted step durations (JSON, e.g. a run folder's fitted/*.json)", show_default="none")]
ModelOption = Annotated[Optional[Path], typer.Option("--model", help="saved tracker, e.g. a network's .pt", show_default="none")]
TrainDataOption = Annotated[Optional[Path], typer.Option(
    "--train-data", help="data folder to fit the tracker on at start-up", show_default="none", callback=existing_folder)]
DashboardOption = Annotated[Optional[str], typer.Option(
    "--dashboard", help="serve the web dashboard at HOST:PORT, e.g. 127.0.0.1:8000 (port 0: a free one)",
    show_default="no dashboard", callback=accepted_by(ServeConfig, "dashboard"))]
VerboseOption = Annotated[bool, typer.Option("--verbose", "-v", help="log every start-up step", show_default="off")]


def _zenoh(connect: Optional[str], listen: Optional[str], mode: Optional[str], scouting: Optional[bool]) -> dict:
    """The Zenoh settings given as flags; those not given are left out."""
    given = {"connect": csv_list(connect), "listen": csv_list(listen), "mode": mode, "scouting": scouting}
    return {k: v for k, v in given.items() if v is not None}


def _tracker(method, task, fitted, model, train_data, exclude=None) -> dict:
    return {"method": method, "task": task, "fitted": fitted, "model": model, "train_data": train_data, "exclude": exclude}


def _logging(verbose: bool) -> None:
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING, format="%(asctime)s %(levelname)s %(name)s: %(message)s")


@reports_data_errors
def serve(
    config: Annotated[Optional[Path], typer.Option("--config", help="YAML file of service options and stations", show_default="none")] = None,
    stations: Annotated[Optional[str], typer.Option(
        "--stations", help="comma-separated station names", show_default="the config file's", callback=station_names)] = None,
    method: MethodOption = None,
    task: TaskOption = None,
    fitted: FittedOption = None,
    model: ModelOption = None,
    train_data: TrainDataOption = None,
    select: Annotated[Optional[str], typer.Option(
        "--select", help="serve only stations matching this key expression chunk, e.g. 'line_a$*'", show_default="all stations",
        callback=accepted_by(ServeConfig, "select"))] = None,
    publish: Annotated[Optional[str], typer.Option(
        "--publish", help="'change': on a change of step; 'frame': after every frame", show_default=_default(ServeConfig, "publish"),
        callback=accepted_by(ServeConfig, "publish"))] = None,
    rate: Annotated[Optional[float], typer.Option(
        "--rate", help="publish every station's state at this rate too (Hz)", show_default=_default(ServeConfig, "rate_hz"),
        callback=accepted_by(ServeConfig, "rate_hz"))] = None,
    stale_after: Annotated[Optional[float], typer.Option(
        "--stale-after", help="seconds of silence before a station is stale", show_default=_default(ServeConfig, "stale_after_s"),
        callback=accepted_by(ServeConfig, "stale_after_s"))] = None,
    state_dir: Annotated[Optional[Path], typer.Option(
        "--state-dir", help="folder of per-station snapshots: resume from them", show_default="no snapshots")] = None,
    dashboard: DashboardOption = None,
    ros: Annotated[Optional[bool], typer.Option(
        "--ros/--no-ros", help="also publish /<station>/assembly_state on ROS 2", show_default=_flag_default(ServeConfig, "ros", "ros"))] = None,
    connect: ConnectOption = None,
    listen: ListenOption = None,
    mode: ModeOption = None,
    scouting: ScoutingOption = None,
    duration: Annotated[Optional[float], typer.Option(
        "--duration", help="stop by itself after this many seconds", show_default="until Ctrl-C or SIGTERM",
        callback=non_negative)] = None,
    verbose: VerboseOption = False,
) -> None:
    """Track the stations' assembly steps live: observations in over Zenoh, states out (stop with Ctrl-C)."""
    from stagetrack.live.config import load_serve_config
    from stagetrack.live.service import Service

    _logging(verbose)
    if config is None and not csv_list(stations):
        raise DataError("give --stations NAMES (comma-separated) or --config FILE (a plant file with its stations)")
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
        n = len(service.stations)
        note(f"serving {n} {_plural('station', n)} as {service.service_id}"
             + (f"; dashboard {service.dashboard_url}" if service.dashboard_url else ""), markup=False)
        wait_for_stop(stop, duration)
    note(f"stopped: {json.dumps(service.stats()['counts'])}", markup=False)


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
    station: Annotated[str, typer.Option("--station", help="station to publish to", callback=station_name)] = "station_1",
    data: Annotated[Optional[Path], typer.Option("--data", help="data folder of the real trial", show_default="none", callback=existing_folder)] = None,
    trial: Annotated[Optional[str], typer.Option(
        "--trial", help="real trial name, e.g. Lack_TV_Bench/0006_black_table_04_02_2019_08_20_12_00", show_default="none")] = None,
    predictions: Annotated[Optional[str], typer.Option(
        "--predictions", help="recognizer whose outputs to replay", show_default=DEFAULT_RECOGNIZER)] = None,
    soft: Annotated[bool, typer.Option("--soft/--top1", help="replay probability vectors instead of top-1", show_default="--top1")] = False,
    noise: Annotated[Optional[float], typer.Option(
        "--noise", help="simulated input at this noise level instead of a recognizer's",
        show_default=f"none; {SYNTHETIC_NOISE:g} with --synthetic", callback=noise_level)] = None,
    synthetic: Annotated[Optional[str], typer.Option(
        "--synthetic", help="replay a synthetic trial of this built-in task", show_default="none",
        callback=checked_by(synthetic_profile))] = None,
    seed: Annotated[int, typer.Option("--seed", help="seed of the synthetic trial", min=0)] = 0,
    speed: Annotated[float, typer.Option("--speed", help="× real time; 0: as fast as possible", callback=non_negative)] = 1.0,
    with_service: Annotated[bool, typer.Option(
        "--serve", help="also run the service in this process (the whole loop in one command)", show_default="off")] = False,
    method: MethodOption = None,
    fitted: FittedOption = None,
    model: ModelOption = None,
    dashboard: DashboardOption = None,
    linger: Annotated[float, typer.Option(
        "--linger", help="with --serve: seconds to keep serving after the replay", callback=non_negative)] = 0.0,
    connect: ConnectOption = None,
    listen: ListenOption = None,
    mode: ModeOption = None,
    scouting: ScoutingOption = None,
    verbose: VerboseOption = False,
) -> None:
    """Play a recorded trial (a real IKEA ASM video's recognizer output, or a synthetic trial) into the service."""
    from stagetrack.live.replay import recorded_trial, replay as play, synthetic_recording

    _logging(verbose)
    if synthetic is not None:
        recording = synthetic_recording(synthetic, seed, SYNTHETIC_NOISE if noise is None else noise)
    elif data is not None and trial is not None:
        recording = recorded_trial(data, trial, predictions, soft, noise)
    else:
        raise typer.BadParameter("give --data and --trial (a real trial) or --synthetic TASK")
    network = _zenoh(connect, listen, mode, scouting)
    with contextlib.ExitStack() as stack:
        if with_service:
            served = _own_service_network(network)
            # Entered as a context: a failure or Ctrl-C later on still stops it, or its Zenoh session keeps the process alive.
            service = stack.enter_context(_demo_service(station, recording, data, method, fitted, model, dashboard, served))
            endpoints = ",".join(served["listen"])
            note(f"service listening on {endpoints}: stagetrack state --connect {endpoints}", markup=False)
            if service.dashboard_url:
                note(f"dashboard: {service.dashboard_url}", markup=False)
            network = {"connect": served["listen"][:1], "scouting": False, "mode": "peer"}
        with ZenohSettings.model_validate(network).open() as session:
            note(f"replaying {recording.trial.name} ({recording.source}, {len(recording.observations)} frames "
                 f"{_pace(recording.trial.fps, speed)}) to station {station}", markup=False)
            subscriber = session.declare_subscriber(state_key(station), _print_state)
            sent = play(session, station, recording, speed)
            time.sleep(max(linger, 0.5) if with_service else 0.5)
            subscriber.undeclare()
    print(f"sent {sent} frames", flush=True)


def _own_service_network(network: dict) -> dict:
    """The Zenoh settings of ``replay --serve``'s service: the flags', listening on ``--listen`` (else a free loopback port).

    Scouting stays off unless asked for, so that a demo meets no other service by chance.
    """
    listen = network.get("listen") or [f"tcp/127.0.0.1:{free_port()}"]
    # The replay and `stagetrack state` connect to the service, so it must listen on a port known in advance.
    if network.get("mode") == "client":
        raise DataError("--mode client: with --serve the service must listen; give peer or router")
    if any(endpoint_port(endpoint) == 0 for endpoint in listen):
        raise DataError(f"--listen: with --serve, give a port other than 0, to connect to (got {','.join(listen)!r})")
    return network | {"listen": listen, "scouting": bool(network.get("scouting"))}


def _pace(fps: float, speed: float) -> str:
    """How fast the frames go out, for the replay's first line."""
    return "as fast as possible" if speed == 0 else f"at {fps:g} fps × {speed:g}"


def _plural(noun: str, n: int) -> str:
    """The noun for ``n`` of it: station, stations."""
    return noun if n == 1 else f"{noun}s"


def _demo_service(station, recording, data, method, fitted, model, dashboard, network: dict):
    """A service for the one station of a replay on Zenoh ``network``, with a tracker that never saw the replayed trial."""
    from stagetrack.live.service import Service

    tracker = _tracker(method or _default(TrackerSpec, "method"), recording.builtin_task, fitted, model, None)
    trackers = None
    if fitted is None and model is None and recording.synthetic:
        trackers = {station: _synthetic_fit(tracker["method"], recording)}
    elif fitted is None and recording.synthetic:
        raise DataError("--model: a synthetic trial has no data to fit step durations on; give --fitted too (the model's task's)")
    elif fitted is None:
        tracker |= {"train_data": data, "exclude": [recording.trial.name]}
    config = ServeConfig.model_validate({
        "stations": [{"name": station}],
        "tracker": None if trackers else {k: v for k, v in tracker.items() if v is not None},
        "zenoh": network,
        "dashboard": dashboard,
    })
    return Service(config, trackers)


def _synthetic_fit(method: str, recording):
    """The tracker fitted on other synthetic trials of the task (another seed), never on the replayed one."""
    from stagetrack.datasets.synthetic import builtin_profiles, synthetic_trials
    from stagetrack.durations import fit_durations
    from stagetrack.live.loading import fitted_tracker

    train = synthetic_trials(builtin_profiles()[recording.builtin_task], 20, seed=1_000)
    return fitted_tracker(method, fit_durations(recording.trial.task, train), train)


def _print_state(sample) -> None:
    from stagetrack.live.schema import parse_state

    state = parse_state(sample.payload.to_bytes(), str(sample.key_expr))
    if state.reason in ("change", "final", "stale", "resume"):
        confidence = "" if state.confidence is None else f"  confidence {state.confidence:.2f}"
        left = "" if state.step_remaining_s is None else f"  {state.step_remaining_s:.1f} s left in step"
        # A result, on stdout (the progress is on stderr): `replay ... | grep step` sees it as it comes.
        print(f"frame {state.frame}: step {state.step_name}{confidence}{left} [{state.reason}]", flush=True)


@reports_data_errors
def state(
    stations: Annotated[Optional[str], typer.Argument(
        help="comma-separated stations", show_default="every served station", callback=station_names)] = None,
    stats: Annotated[bool, typer.Option("--stats", help="print every service's counters instead", show_default="off")] = False,
    timeout: Annotated[float, typer.Option("--timeout", help="seconds to wait for answers", callback=non_negative)] = 2.0,
    connect: ConnectOption = None,
    mode: ModeOption = None,
    scouting: ScoutingOption = None,
) -> None:
    """Ask the services for the current state of stations (one JSON line each); exit status 1 if one did not answer."""
    import zenoh

    from stagetrack.live.schema import parse_state
    from stagetrack.live.service import stats_key

    network = _zenoh(connect, None, mode, scouting)
    wanted = None if stats else csv_list(stations) or None
    keys = [stats_key("*")] if stats else [state_key(s) for s in wanted or ["*"]]
    answered = set()
    with ZenohSettings.model_validate(network).open() as session:
        time.sleep(0.3)  # let the peers discover each other
        for key in keys:
            for reply in session.get(key, target=zenoh.QueryTarget.ALL, timeout=timeout):
                if reply.ok is not None:
                    payload = reply.ok.payload.to_bytes()
                    print(payload.decode() if stats else parse_state(payload, key).model_dump_json())
                    answered.add(station_of(str(reply.ok.key_expr)))
    silent = _silent(wanted, answered)
    if silent:
        note(f"no answer within {timeout:g} s from {silent}", markup=False)
        raise typer.Exit(1)


def _silent(wanted: Optional[list[str]], answered: set[str]) -> str:
    """Who did not answer a query: the stations asked for by name, or (none named) any service at all."""
    if wanted is None:
        return "" if answered else "any service (is one running, and reachable with --connect?)"
    missing = [name for name in dict.fromkeys(wanted) if name not in answered]
    return f"{_plural('station', len(missing))} {', '.join(missing)}" if missing else ""


def free_port() -> int:
    """A TCP port on the loopback interface that is free now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
