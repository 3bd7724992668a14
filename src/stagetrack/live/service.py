"""The live service: stations' trackers behind Zenoh, one process for many stations.

For every station it serves, the service subscribes to ``stagetrack/<station>/obs``, feeds each
observation to the station's tracker, and publishes ``stagetrack/<station>/state`` when the step
changes (or after every frame) and, for every station, at a fixed rate; it answers queries on the
state key and holds a liveliness token ``stagetrack/<station>/alive``. Which stations a process
serves is given by a key expression (``select``), so that several processes share a plant's
stations. Bad messages are counted and logged, never fatal. With a ``state_dir`` each station's
snapshot is written at the publishing rate and on shutdown, and read back on start.
"""

from __future__ import annotations

import json
import logging
import sys
import threading
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from threadpoolctl import threadpool_limits

from stagetrack.errors import DataError
from stagetrack.live.config import ServeConfig
from stagetrack.live.loading import build_trackers
from stagetrack.live.schema import PREFIX, StateMessage, alive_key, obs_key, parse_obs, state_key, station_of
from stagetrack.live.station import LateFrame, Station, read_snapshot, write_snapshot
from stagetrack.trackers import Tracker

log = logging.getLogger(__name__)

#: Seconds to wait for other services' liveliness tokens when checking that no station is served twice.
LIVELINESS_CHECK_S = 0.5
#: Log the first few problems of each kind, then one in this many, so that a flood cannot flood the log.
LOG_EVERY = 1000
LOG_FIRST = 10


def stats_key(service_id: str) -> str:
    """Key expression of a service's counters (a verbatim chunk: ``stagetrack/*/...`` never matches it)."""
    return f"{PREFIX}/@stats/{service_id}"


class Service:
    """Serve the stations of ``config`` (``trackers``: prebuilt trackers by station, else built from the config)."""

    def __init__(self, config: ServeConfig, trackers: dict[str, Tracker] | None = None) -> None:
        self.config = config
        served = selected_stations(config)
        if trackers is None:
            trackers = build_trackers({s.name: config.tracker_spec(s) for s in served})
        every_frame = config.publish == "frame"
        self.stations = {s.name: Station(s.name, trackers[s.name], every_frame) for s in served}
        self.counts: Counter[str] = Counter()
        self._counts_lock = threading.Lock()
        #: Called with every published state (the ROS 2 bridge listens here).
        self.listeners: list[Callable[[StateMessage], None]] = []
        self._stopping = threading.Event()
        self._closed = False
        self._session = None
        self._ticker: threading.Thread | None = None
        self._extras: list[Any] = []
        #: The dashboard's address once started (None: no dashboard).
        self.dashboard_url: str | None = None

    # -- life cycle --------------------------------------------------------------------------------

    def start(self) -> Service:
        """Join Zenoh, resume from snapshots, declare everything and start publishing."""
        import zenoh

        resumed = self._restore()
        # Zenoh's own log (RUST_LOG=warn for more): errors only by default.
        zenoh.init_log_from_env_or("error")
        self._session = self.config.zenoh.open()
        self.service_id = str(self._session.zid())
        # One BLAS thread for the whole process, before the subscriber delivers the first
        # observation: a tracker's small matrix products only lose by being split across threads
        # that compete with Zenoh's for the cores (with two, the p99 latency of hmm at 200
        # stations × 30 fps was 17-21 ms, with one 7 ms).
        self._blas_limits = threadpool_limits(limits=1, user_api="blas")
        try:
            self._declare(zenoh)
            for name in resumed:
                self._publish(self.stations[name], "resume")
        except BaseException:
            # An open session keeps the process from exiting: leave Zenoh before reporting.
            for extra in self._extras:
                extra.close()
            self._session.close()
            self._blas_limits.restore_original_limits()
            raise
        self._ticker = threading.Thread(target=self._tick, name="stagetrack-ticker", daemon=True)
        self._ticker.start()
        log.info("serving %d stations (%s) as %s", len(self.stations), ", ".join(self.stations), self.service_id)
        return self

    def _declare(self, zenoh) -> None:
        self._check_not_served_elsewhere()
        # Block: a subscriber that cannot keep up slows the service down instead of missing a change
        # of step. (Not express: Zenoh's batching of what queues up meanwhile costs less under load.)
        block = zenoh.CongestionControl.BLOCK
        self._publishers = {name: self._session.declare_publisher(state_key(name), congestion_control=block) for name in self.stations}
        self._declared = [
            self._session.declare_queryable(state_key(name), self._answer(station), complete=True)
            for name, station in self.stations.items()
        ]
        self._declared.append(self._session.declare_queryable(stats_key(self.service_id), self._answer_stats))
        self._start_extras()
        # Zenoh's default, indirect callback: one Python thread takes the samples from a queue. A
        # direct callback on Zenoh's receiving threads skips the queue but enters Python from a
        # foreign thread for every sample, which cost a quarter more CPU per observation.
        self._subscriber = self._session.declare_subscriber(obs_key(self.config.select), self._on_sample)
        # Tokens last: a client that sees a station alive finds everything else declared and running.
        self._declared += [self._session.liveliness().declare_token(alive_key(name)) for name in self.stations]

    def stop(self) -> None:
        """Stop taking observations, publish and snapshot every station's final state, leave Zenoh."""
        if self._session is None or self._closed:
            return
        self._stopping.set()
        if self._ticker is not None:
            self._ticker.join()
        self._subscriber.undeclare()
        self._closed = True
        for station in self.stations.values():
            self._publish(station, "final")
        self._write_snapshots(only_dirty=False)
        for extra in reversed(self._extras):
            extra.close()
        for entity in self._declared:
            entity.undeclare()
        self._session.close()
        self._blas_limits.restore_original_limits()
        log.info("stopped; counts %s", dict(self.counts))

    def __enter__(self) -> Service:
        return self.start()

    def __exit__(self, *exc_info) -> None:
        self.stop()

    def _start_extras(self) -> None:
        if self.config.dashboard:
            from stagetrack.live.dashboard import DashboardServer

            server = DashboardServer(self, self.config.dashboard).start()
            self._extras.append(server)
            self.dashboard_url = server.url
        if self.config.ros:
            from stagetrack.live.ros import RosBridge

            bridge = RosBridge(list(self.stations), node_name=f"stagetrack_{self.service_id[:8]}")
            self.listeners.append(bridge.publish)
            self._extras.append(bridge)

    # -- input -------------------------------------------------------------------------------------

    def _on_sample(self, sample) -> None:
        # A Zenoh callback: it must never raise, whatever arrives.
        try:
            self._take(str(sample.key_expr), sample.payload.to_bytes())
        except Exception:  # noqa: BLE001 - a bug in one message must not stop the service
            self._problem("error", "unexpected error on %s", str(sample.key_expr), exc_info=True)

    def _count(self, kind: str) -> int:
        # Zenoh calls back from several threads; += on a Counter is not atomic.
        with self._counts_lock:
            self.counts[kind] += 1
            return self.counts[kind]

    def _take(self, key: str, payload: bytes) -> None:
        self._count("received")
        _one_torch_thread()
        name = station_of(key)
        station = self.stations.get(name)
        if station is None:
            self._problem("unknown_station", "%s: station %r is not served by this process", key, name)
            return
        if self._closed:
            self._count("after_stop")
            return
        try:
            message = parse_obs(payload, key)
        except DataError as error:
            with station.lock:
                station.counts["malformed"] += 1
            self._problem("malformed", "%s", error)
            return
        # Sent under the station's (reentrant) lock, so that its states leave in the order of their seq.
        with station.lock:
            try:
                state = station.observe(message)
            except LateFrame as late:
                self._problem(late.kind, "%s: %s", key, late)
                return
            except DataError as error:
                self._problem("invalid", "%s frame %d: %s", key, message.frame, error)
                return
            if state is not None:
                self._send(state)

    def _problem(self, kind: str, text: str, *args, exc_info: bool = False) -> None:
        """Count a bad message and log it, the first few of each kind and then one in ``LOG_EVERY``."""
        n = self._count(kind)
        if n <= LOG_FIRST or n % LOG_EVERY == 0:
            log.warning(f"[{kind} #{n}] {text}", *args, exc_info=exc_info)

    # -- output ------------------------------------------------------------------------------------

    def _send(self, state: StateMessage) -> None:
        self._publishers[state.station].put(state.model_dump_json())
        self._count("published")
        for listener in self.listeners:
            listener(state)

    def _publish(self, station: Station, reason: str) -> None:
        with station.lock:
            self._send(station.publish(reason))

    def _answer(self, station: Station) -> Callable:
        def reply(query) -> None:
            query.reply(state_key(station.name), station.current().model_dump_json())

        return reply

    def _answer_stats(self, query) -> None:
        query.reply(stats_key(self.service_id), json.dumps(self.stats()))

    def stats(self) -> dict[str, Any]:
        """The service's counters and every station's."""
        return {
            "service": self.service_id,
            "counts": self._copy(self.counts, self._counts_lock),
            "stations": {name: self._copy(s.counts, s.lock) for name, s in self.stations.items()},
        }

    @staticmethod
    def _copy(counts: Counter, lock: threading.Lock) -> dict[str, int]:
        with lock:
            return dict(counts)

    def _tick(self) -> None:
        period = 1.0 / self.config.rate_hz
        while not self._stopping.wait(period):
            for station in self.stations.values():
                with station.lock:
                    stale = station.check_stale(self.config.stale_after_s)
                    self._send(stale or station.publish("rate"))
                if stale is not None:
                    self._log_stale(station)
            self._write_snapshots(only_dirty=True)

    def _log_stale(self, station: Station) -> None:
        # A station that never had input is waiting for its recognizer, which is no news at start-up.
        # Its state says stale all the same: a robot must not take "no input yet" for "live".
        if station.waiting():
            log.info("station %s: no observation yet after %.1f s", station.name, self.config.stale_after_s)
        else:
            log.warning("station %s is stale: no observation for %.1f s", station.name, self.config.stale_after_s)

    # -- snapshots and checks ----------------------------------------------------------------------

    def _snapshot_path(self, station: str) -> Path:
        return self.config.state_dir / f"{station}.json"

    def _write_snapshots(self, only_dirty: bool) -> None:
        if self.config.state_dir is None:
            return
        self.config.state_dir.mkdir(parents=True, exist_ok=True)
        for name, station in self.stations.items():
            if station.dirty or not only_dirty:
                write_snapshot(self._snapshot_path(name), station.snapshot())

    def _restore(self) -> list[str]:
        """Resume every station that has a snapshot in ``state_dir``; the names of those resumed."""
        if self.config.state_dir is None:
            return []
        resumed = []
        for name, station in self.stations.items():
            path = self._snapshot_path(name)
            if path.exists():
                station.restore(read_snapshot(path), str(path))
                log.info("station %s resumed at step %d, frame %s", name, station.tracker.step_, station.frame)
                resumed.append(name)
        return resumed

    def _check_not_served_elsewhere(self) -> None:
        """Refuse to serve a station whose liveliness token another process already holds."""
        replies = self._session.liveliness().get(alive_key(self.config.select), timeout=LIVELINESS_CHECK_S)
        taken = sorted({station_of(str(r.ok.key_expr)) for r in replies if r.ok is not None} & set(self.stations))
        if taken:
            raise DataError(f"stations {taken} are already served by another stagetrack service")


_thread = threading.local()


def _one_torch_thread() -> None:
    """One intra-op torch thread in the calling thread (once per thread).

    OpenMP's thread count is a per-thread setting: Zenoh's receiving threads, which run the
    networks here, do not inherit the main thread's ``torch.set_num_threads(1)``, and two threads
    per small network are many times slower than one on a busy machine.
    """
    if not getattr(_thread, "torch_set", False):
        _thread.torch_set = True
        if "torch" in sys.modules:
            sys.modules["torch"].set_num_threads(1)


def selected_stations(config: ServeConfig) -> list:
    """The stations of the configuration that match its ``select`` key expression (all, by default)."""
    import zenoh

    selected = zenoh.KeyExpr(obs_key(config.select))
    served = [s for s in config.stations if selected.intersects(obs_key(s.name))]
    if not served:
        raise DataError(f"select {config.select!r} (--select, or select: in the plant file) matches none of the stations "
                        f"{[s.name for s in config.stations]}")
    return served
