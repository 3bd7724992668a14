"""Helpers of the live tests: loopback Zenoh sessions without multicast scouting, bounded waits, service processes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh", reason="the live extra (eclipse-zenoh) is not installed")

from stagetrack.cli.live import free_port  # noqa: E402
from stagetrack.live.config import ZenohSettings  # noqa: E402
from stagetrack.live.schema import StateMessage, alive_key, obs_key, parse_state, state_key  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def endpoint() -> str:
    """A fresh loopback endpoint: tests never meet through multicast scouting."""
    return f"tcp/127.0.0.1:{free_port()}"


def network(listen: list[str] = (), connect: list[str] = ()) -> dict:
    """Zenoh settings of a loopback-only peer, as a configuration dict."""
    return {"listen": list(listen), "connect": list(connect), "scouting": False}


@contextmanager
def client(*connect: str):
    """A Zenoh session connected to the given endpoints only."""
    session = zenoh.open(ZenohSettings.model_validate(network(connect=connect)).zenoh_config())
    try:
        yield session
    finally:
        session.close()


def wait_until(condition: Callable[[], bool], timeout_s: float = 10.0, what: str = "condition") -> None:
    """Poll ``condition`` until it holds; fail the test after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.02)


def wait_for_states(session, stations: list[str], timeout_s: float) -> dict[str, StateMessage]:
    """Query the current state of ``stations`` until each has answered or ``timeout_s`` has passed."""
    found: dict[str, StateMessage] = {}
    deadline = time.monotonic() + timeout_s
    while len(found) < len(stations) and time.monotonic() < deadline:
        for name in (s for s in stations if s not in found):
            for reply in session.get(state_key(name), target=zenoh.QueryTarget.ALL, timeout=0.5):
                if reply.ok is not None:
                    found[name] = parse_state(reply.ok.payload.to_bytes(), state_key(name))
        if len(found) < len(stations):
            time.sleep(0.05)
    return found


def wait_alive(session, station: str, timeout_s: float = 15.0) -> None:
    """Wait until a service holds the station's liveliness token."""
    wait_until(lambda: any(r.ok is not None for r in session.liveliness().get(alive_key(station), timeout=0.5)),
               timeout_s, f"station {station} to be alive")


def observation_publisher(session, station: str, **options):
    """A publisher of the station's observations, once the station is alive and the service's subscriber matches it."""
    wait_alive(session, station)
    publisher = session.declare_publisher(obs_key(station), **options)
    wait_until(lambda: publisher.matching_status.matching, what="the service's subscriber")
    return publisher


class StateLog:
    """Collects the validated state messages of a key expression."""

    def __init__(self, session, key: str = "stagetrack/*/state") -> None:
        self.states: list[StateMessage] = []
        self._subscriber = session.declare_subscriber(key, lambda s: self.states.append(
            parse_state(s.payload.to_bytes(), str(s.key_expr))))

    def of(self, station: str, *reasons: str) -> list[StateMessage]:
        """The station's states (of the given reasons), in publication order."""
        found = [s for s in list(self.states) if s.station == station and (not reasons or s.reason in reasons)]
        return sorted(found, key=lambda s: s.seq)

    def has(self, station: str, frame: int, *reasons: str) -> bool:
        """True once a state of the station at ``frame`` (of the given reasons) has arrived."""
        return any(s.frame == frame for s in self.of(station, *reasons))


def steps_per_frame(changes: list[StateMessage], frames: range) -> np.ndarray:
    """The step at each of ``frames`` from the states published on each change: a step holds until the next one."""
    ordered = [s for s in changes if s.frame is not None]
    published = np.searchsorted([s.frame for s in ordered], list(frames), side="right") - 1
    assert published.min() >= 0, "no state was published at or before the first frame"
    return np.array([ordered[i].step for i in published])


@contextmanager
def service_process(*args: str, timeout_s: float = 20.0, command: str = "serve"):
    """``stagetrack serve ARGS`` (or another ``command``) in a child process; stopped with SIGTERM on leaving (see stop())."""
    # faulthandler: a service that does not stop dumps every thread's stack (see stop()).
    env = os.environ | {"PYTHONUNBUFFERED": "1", "PYTHONFAULTHANDLER": "1"}
    process = subprocess.Popen([str(Path(sys.executable).parent / "stagetrack"), command, *args], cwd=REPO, env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        yield process
    finally:
        stop(process, timeout_s)


def stop(process: subprocess.Popen, timeout_s: float = 20.0) -> tuple[str, str]:
    """SIGTERM, wait; after ``timeout_s`` abort it and show where it hung (its stderr). The process's output."""
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
    try:
        out, err = process.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        # SIGABRT makes faulthandler print every thread's stack before the process dies.
        process.send_signal(signal.SIGABRT)
        try:
            out, err = process.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            out, err = process.communicate()
        sys.stderr.write(f"the service did not stop within {timeout_s} s after SIGTERM; its stderr:\n{err}\n")
    return out, err
