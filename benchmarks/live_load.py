"""Load test of the live service on loopback: N stations × R observations/s for D seconds through one process.

    python benchmarks/live_load.py [--stations 200] [--rate 30] [--duration 60] [--methods baseline-prob] [--out DIR]
    python benchmarks/live_load.py --find-max [--methods baseline,baseline-prob,hmm,hsmm,task-lstm,action-lstm,trial-lstm] [--out DIR]

A ``stagetrack serve`` child process serves the stations (``--publish frame``: one state per
observation, so that every observation's latency is seen); this process publishes every
station's observations at the rate (the frames of synthetic HA4M gear-train trials, labelled
synthetic, 10 % simulated noise; a new trial id at the end of each trial) and subscribes to every
state. Measured: observations sent and taken by the service (none may be lost), states
received, the latency from an observation's send time to its state's arrival (p50, p99; the
target is 10 ms at p99), the throughput, and the CPU time of the service process (percent of one
core). ``--find-max`` runs ``--probe-duration`` second loads at growing station counts and
reports, per tracker, the largest count that meets the targets. Everything runs on 127.0.0.1, in
bounded time; the service is stopped at the end of each run. Prints Markdown tables; ``--out DIR``
also writes a run folder (:func:`stagetrack.run_folder.write_measurements`): ``results.csv`` is the
table of runs, or with ``--find-max`` the table of largest station counts, and ``config.json``
keeps every run's full record (failed probes, bad-message counts and the service's last log lines
included).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import multiprocessing
import time
from pathlib import Path

import numpy as np
import zenoh

from stagetrack.cli.live import free_port
from stagetrack.datasets.synthetic import builtin_profiles, synthetic_trials
from stagetrack.durations import fit_durations
from stagetrack.errors import DataError
from stagetrack.live.config import ZenohSettings
from stagetrack.live.replay import wait_for_subscriber
from stagetrack.observations import SimulatedNoise
from stagetrack.run_folder import RunStart, script_command, write_measurements
from stagetrack.trackers import make_tracker

TASK = "ha4m_gear_train"
P99_TARGET_MS = 10.0
#: A count passes when the sending keeps this share of its pace, nothing is lost and p99 is within the target.
RATE_SHARE = 0.99
# Speed does not depend on how well a network learned: one epoch is enough to time it.
FIT_PARAMS = {
    "task-lstm": {"epochs": 1, "min_steps": 0},
    "action-lstm": {"epochs": 1, "min_steps": 0},
    "trial-lstm": {"max_epochs": 1},
}
SERVICE_START_S = 120.0
DRAIN_S = 30.0
MAX_STATIONS = 3200
MIN_STATIONS = 10
STATS_TRIES = 6
#: How early a frame may be sent: the load script wakes at most once per this many seconds.
SEND_SLACK_S = 0.001


def tracker_files(method: str, folder: Path) -> dict:
    """The tracker section of the service's configuration: fitted durations, and a saved network where needed."""
    trials = synthetic_trials(builtin_profiles()[TASK], 10, seed=7)
    fitted = fit_durations(trials[0].task, trials)
    fitted_path = folder / "fitted.json"
    fitted.save(fitted_path)
    spec = {"method": method, "fitted": str(fitted_path)}
    tracker = make_tracker(method, fitted, **FIT_PARAMS.get(method, {}))
    if hasattr(tracker, "save"):
        spec["model"] = str(tracker.fit(trials).save(folder / f"{method}.pt"))
    return spec


def observation_stream(n: int) -> list[tuple[str, int]]:
    """(trial name, class id) of every frame of ``n`` synthetic trials with simulated noise, one trial after another."""
    trials = synthetic_trials(builtin_profiles()[TASK], n, seed=11)
    ids = trials[0].task.action_ids
    return [(t.name, ids[a]) for t in trials for a in SimulatedNoise(0.1, 0).observations(t)]


def receive_states(endpoint: str, n_stations: int, expected: int, ready, done, out: str) -> None:
    """In a process of its own: record every ``frame`` state's latency until ``expected`` arrived or ``done`` is set.

    ``ready`` is set once every station's state has arrived (the routes stand). Latency is the arrival
    time minus the observation's timestamp, both ``time.time()`` of this machine.
    """
    latencies, seen = [], set()

    def on_state(sample) -> None:
        arrived = time.time()
        state = json.loads(sample.payload.to_bytes())
        if state["reason"] == "frame":
            latencies.append(arrived - state["obs_timestamp"])
        elif len(seen) < n_stations:
            seen.add(state["station"])
            if len(seen) == n_stations:
                ready.set()

    settings = ZenohSettings(connect=[endpoint], scouting=False)
    with zenoh.open(settings.zenoh_config()) as session:
        subscriber = session.declare_subscriber("stagetrack/*/state", on_state)
        while not done.wait(0.05) and len(latencies) < expected:
            pass
        subscriber.undeclare()
    np.save(out, np.array(latencies))


class Run:
    """One load run: the service process, the state receiver's process, the publishers and the counts."""

    def __init__(self, method: str, n_stations: int, rate: float, duration: float, folder: Path) -> None:
        self.method, self.n, self.rate, self.duration = method, n_stations, rate, duration
        self.stations = [f"s{i:04d}" for i in range(n_stations)]
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.folder = folder
        config = {
            "tracker": tracker_files(method, folder),
            "stations": [{"name": s} for s in self.stations],
            "zenoh": {"listen": [self.endpoint], "scouting": False},
            "publish": "frame",
            "rate_hz": 1.0,
            "stale_after_s": 30.0,
        }
        self.config_path = folder / f"plant-{method}-{n_stations}.yaml"
        self.config_path.write_text(json.dumps(config))

    def execute(self) -> dict:
        """Start the service and the receiver, load the service, stop both; the figures."""
        stagetrack = str(Path(sys.executable).parent / "stagetrack")
        # A file, not a pipe: a pipe nobody reads would block the service once its log fills it.
        log = open(self.folder / f"serve-{self.method}-{self.n}.log", "w")
        service = subprocess.Popen([stagetrack, "serve", "--config", str(self.config_path)], stdout=log, stderr=log)
        # Spawned, not forked: a Zenoh runtime's threads do not survive a fork.
        context = multiprocessing.get_context("spawn")
        ready, done, out = context.Event(), context.Event(), str(self.folder / "latencies.npy")
        expected = int(round(self.duration * self.rate)) * self.n
        receiver = context.Process(target=receive_states, args=(self.endpoint, self.n, expected, ready, done, out))
        receiver.start()
        try:
            with zenoh.open(ZenohSettings(connect=[self.endpoint], scouting=False).zenoh_config()) as session:
                block = zenoh.CongestionControl.BLOCK
                publishers = [session.declare_publisher(f"stagetrack/{s}/obs", congestion_control=block) for s in self.stations]
                for publisher in publishers:
                    wait_for_subscriber(publisher, SERVICE_START_S)
                if not ready.wait(SERVICE_START_S):
                    raise RuntimeError("the receiver never saw every station's state")
                cpu_before, begin = process_cpu_s(service.pid), time.monotonic()
                sent, elapsed = self.load(publishers)
                stats = drained_stats(session, sent)
                # Until the service has taken everything: a backlog drained after the sending counts too.
                busy = time.monotonic() - begin
                cpu = process_cpu_s(service.pid) - cpu_before
                receiver.join(DRAIN_S)
                done.set()
                receiver.join(DRAIN_S)
        finally:
            done.set()
            service.send_signal(signal.SIGTERM)
            try:
                service.wait(timeout=30)
            except subprocess.TimeoutExpired:
                service.kill()
            receiver.join(DRAIN_S)
            if receiver.is_alive():
                receiver.kill()
            log.close()
            service_log = Path(log.name).read_text().splitlines()
        taken = processed(stats)
        latency_ms = 1000 * np.load(out)
        return {
            "method": self.method, "stations": self.n, "rate_per_station": self.rate, "target_s": self.duration,
            "duration_s": round(elapsed, 2),
            "sent": sent, "processed": taken, "lost": sent - taken, "states": len(latency_ms),
            "throughput_per_s": round(taken / elapsed, 1), "drain_s": round(busy - elapsed, 2),
            "p50_ms": round(float(np.percentile(latency_ms, 50)), 2), "p99_ms": round(float(np.percentile(latency_ms, 99)), 2),
            "max_ms": round(float(latency_ms.max()), 2),
            "service_cpu_percent": round(100 * cpu / busy, 1),
            "bad_messages": {k: v for k, v in stats["counts"].items() if k not in ("received", "published")},
            "service_log": service_log[-5:],
        }

    def load(self, publishers: list) -> tuple[int, float]:
        """Publish every station's next frame at every tick of the rate, for the duration; frames sent and seconds."""
        stream = observation_stream(12)
        # The stations' cameras are not synchronised: station i sends at its own phase i / n of the period.
        period, ticks = 1.0 / self.rate, int(round(self.duration * self.rate))
        sent, begin = 0, time.monotonic()
        for tick in range(ticks):
            for i, publisher in enumerate(publishers):
                delay = begin + (tick + i / self.n) * period - time.monotonic()
                # A frame due within SEND_SLACK_S goes now: one sleep per message would make this
                # script, on the service's machine, wake 6,000 times a second.
                if delay > SEND_SLACK_S:
                    time.sleep(delay)
                # Each station walks the trials from its own offset, so that the stations differ.
                trial, action = stream[(tick + 97 * i) % len(stream)]
                publisher.put(json.dumps({"timestamp": time.time(), "frame": tick, "action": action, "trial": trial}))
                sent += 1
        return sent, time.monotonic() - begin


class Overloaded(RuntimeError):
    """The service did not answer within the bounds of the run."""


def service_stats(session) -> dict:
    """The service's counters, asked for until it answers (it may be busy draining)."""
    for _ in range(STATS_TRIES):
        for reply in session.get("stagetrack/@stats/*", timeout=5):
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_bytes())
    raise Overloaded(f"the service did not answer the stats query within {5 * STATS_TRIES} s")


def drained_stats(session, sent: int) -> dict:
    """The service's counters once it has taken every observation sent, or made no progress for ``DRAIN_S``."""
    stats, last, since = service_stats(session), -1, time.monotonic()
    while processed(stats) < sent and time.monotonic() - since < DRAIN_S:
        if processed(stats) != last:
            last, since = processed(stats), time.monotonic()
        time.sleep(0.5)
        stats = service_stats(session)
    return stats


def processed(stats: dict) -> int:
    """Observations the service has fed to its trackers."""
    return sum(s.get("processed", 0) for s in stats["stations"].values())


def process_cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def passes(result: dict) -> bool:
    """No observation lost, p99 within the target, and the sending kept its pace (the service did not push back)."""
    return ("failed" not in result and result["lost"] == 0 and result["p99_ms"] <= P99_TARGET_MS
            and result["duration_s"] <= result["target_s"] / RATE_SHARE)


def attempt(method: str, n: int, rate: float, duration: float, folder: Path) -> dict:
    """One run's figures, or a record of why it failed; printed as a JSON line.

    A service that never came up (DataError) is started once more before the run counts as failed.
    """
    for attempt_no in (1, 2):
        try:
            result = Run(method, n, rate, duration, folder).execute()
            break
        except (Overloaded, DataError) as error:
            result = {"method": method, "stations": n, "rate_per_station": rate, "failed": str(error), "attempt": attempt_no}
            if isinstance(error, Overloaded):
                break
    print(json.dumps(result), flush=True)
    return result


def find_max(method: str, rate: float, duration: float, start: int, folder: Path) -> tuple[int, list[dict]]:
    """The largest station count that passes: doubling (or halving) from ``start``, then one bisection."""
    results: list[dict] = []

    def probe(n: int) -> bool:
        results.append(attempt(method, n, rate, duration, folder))
        return passes(results[-1])

    n = start
    if probe(n):
        while 2 * n <= MAX_STATIONS and probe(2 * n):
            n *= 2
        passing, failing = n, 2 * n
    else:
        while n > MIN_STATIONS and not probe(n // 2):
            n //= 2
        passing, failing = (n // 2, n) if n > MIN_STATIONS else (0, n)
    if passing and failing <= MAX_STATIONS and probe((passing + failing) // 2):
        passing = (passing + failing) // 2
    return passing, results


def main() -> None:
    """Run the loads (or the searches), print the tables and, with ``--out``, write the run folder."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--stations", type=int, default=200)
    parser.add_argument("--rate", type=float, default=30.0, help="observations per second and station")
    parser.add_argument("--duration", type=float, default=60.0, help="seconds of load")
    parser.add_argument("--methods", default="baseline-prob", help="comma-separated trackers")
    parser.add_argument("--find-max", action="store_true", help="search the largest station count per tracker")
    parser.add_argument("--probe-duration", type=float, default=10.0, help="seconds per run of --find-max")
    parser.add_argument("--out", type=Path, help="run folder to write results.csv and config.json to")
    started = RunStart.now()
    args = parser.parse_args()
    command = script_command(__file__, sys.argv[1:])
    print(f"$ {command}")
    runs: list[dict] = []
    max_stations: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for method in args.methods.split(","):
            if args.find_max:
                max_stations[method], probes = find_max(method, args.rate, args.probe_duration, 100, Path(tmp))
                runs += probes
            else:
                runs.append(attempt(method, args.stations, args.rate, args.duration, Path(tmp)))
    rows = run_rows(runs)
    print_runs(rows)
    failures = [] if args.find_max else [f"{r['method']}: {r['failed']}" for r in runs if "failed" in r]
    for failure in failures:
        print(f"- failed: {failure}")
    if args.find_max:
        rows = [{"tracker": method, "largest station count": best} for method, best in max_stations.items()]
        print(f"\n| tracker | largest station count at {args.rate:g} obs/s, p99 ≤ {P99_TARGET_MS:g} ms, none lost |")
        print("| --- | ---: |\n" + "\n".join(f"| {r['tracker']} | {r['largest station count']:,} |" for r in rows))
    if args.out is not None:
        notes = ["synthetic trials: every station publishes frames of synthetic HA4M gear-train trials, "
                 "10 % simulated noise"] + [f"failed: {failure}" for failure in failures]
        if args.find_max:
            notes.append(f"largest station count at {args.rate:g} obs/s per station with p99 <= {P99_TARGET_MS:g} ms, "
                         f"none lost and the sending's pace kept ({args.probe_duration:g} s probes)")
        write_measurements(args.out, rows, command, notes, started, task=TASK, rate_per_station=args.rate,
                           find_max=args.find_max, p99_target_ms=P99_TARGET_MS, runs=runs)


def run_rows(runs: list[dict]) -> list[dict]:
    """The table of every run that finished, one row per run, in its columns."""
    return [{
        "tracker": r["method"], "stations": r["stations"], "obs/s per station": r["rate_per_station"],
        "seconds": r["duration_s"], "sent": r["sent"], "lost": r["lost"], "throughput (obs/s)": r["throughput_per_s"],
        "p50 (ms)": r["p50_ms"], "p99 (ms)": r["p99_ms"], "service CPU (% of a core)": r["service_cpu_percent"],
    } for r in runs if "failed" not in r]


def print_runs(rows: list[dict]) -> None:
    """The table of runs in Markdown."""
    print("\n| tracker | stations × obs/s | seconds | sent | lost | throughput (obs/s) | p50 (ms) | p99 (ms) | service CPU (% of a core) |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in rows:
        print(f"| {r['tracker']} | {r['stations']} × {r['obs/s per station']:g} | {r['seconds']:.0f} | {r['sent']:,} | {r['lost']} "
              f"| {r['throughput (obs/s)']:,.0f} | {r['p50 (ms)']:.2f} | {r['p99 (ms)']:.2f} | {r['service CPU (% of a core)']:.0f} |")


if __name__ == "__main__":
    main()
