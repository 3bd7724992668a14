"""Configuration of ``stagetrack serve``: command-line flags or a YAML file, validated by pydantic.

A YAML file holds the Zenoh settings, the service settings, a default tracker and the stations;
a station may override any field of the tracker::

    zenoh: {mode: peer, listen: ["tcp/127.0.0.1:7447"]}
    rate_hz: 2
    state_dir: runs/live/state
    tracker: {method: baseline-prob, fitted: runs/real/hsmm-timing/fitted/lack_tv_bench__split0.json}
    stations:
      - name: cell_1
      - name: cell_2
        tracker: {method: hmm, task: lack_side_table, train_data: ../shared/data}

A station that names a task other than the default tracker's (its ``task``, else its fitted
file's) inherits neither ``fitted`` nor ``model`` from it, since both belong to the default's task:
above, cell_2 is fitted at start-up on its own task's trials. (The fitted files are those of
``stagetrack bench noise --data ../shared/data --split-seeds 3 --methods
baseline,baseline-prob,hmm,hmm-viterbi,hsmm --out runs/real/hsmm-timing``.)
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any, Literal, Optional

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from stagetrack.config import read_options
from stagetrack.datasets.synthetic import SYNTHETIC_PREFIX
from stagetrack.durations import FittedTask
from stagetrack.errors import DataError
from stagetrack.live.schema import STATION_PATTERN
from stagetrack.task import describe_validation_error, load_task

#: The tracker fields that belong to one task: a station of another task does not inherit them.
TASK_FIELDS = ("fitted", "model")
#: Zenoh's protocols whose address is HOST:PORT.
IP_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
#: How a Zenoh endpoint is written, for error messages.
ENDPOINT_FORM = "PROTOCOL/ADDRESS, e.g. tcp/127.0.0.1:7447"


def host_port(address: str, form: str = "HOST:PORT, e.g. 127.0.0.1:8000") -> tuple[str, int]:
    """The host and port of ``HOST:PORT`` (port 0: any free one; an IPv6 host in brackets); a ValueError saying what ``form`` was expected."""
    host, _, port = address.rpartition(":")
    host = host.removeprefix("[").removesuffix("]") if host.startswith("[") else host
    if not host or not port.isdigit():
        raise ValueError(f"expected {form}")
    if int(port) > 65535:
        raise ValueError("port must be 0..65535")
    return host, int(port)


def endpoint_port(endpoint: str) -> int | None:
    """The port of a Zenoh endpoint whose address is HOST:PORT (None for other protocols); a ValueError if malformed."""
    protocol, _, address = endpoint.partition("/")
    address = re.split(r"[?#]", address)[0]
    if not re.fullmatch(r"[a-z][a-z0-9-]*", protocol) or not address:
        raise ValueError(f"expected {ENDPOINT_FORM}")
    return host_port(address, ENDPOINT_FORM)[1] if protocol in IP_PROTOCOLS else None


def zenoh_problem(error: Exception) -> str:
    """Zenoh's error message without its Rust wrappers and source locations (``at /root/.cargo/...rs:61.``)."""
    text = str(error)
    wrapped = re.search(r'msg: "(.*?)", location', text)
    return re.sub(r" at \S+\.rs:\d+\.?", "", wrapped.group(1) if wrapped else text)


class TrackerSpec(BaseModel):
    """Where a station's tracker comes from.

    ``fitted``: a fitted-durations JSON (:meth:`~stagetrack.durations.FittedTask.save`; it names
    the task). ``model``: a saved tracker (a network's ``.pt``, or any method with a class method
    ``load(path, fitted)``), loaded that way. ``train_data``: a data folder whose trials (of every
    task, but those in ``exclude``) the tracker is fitted on at start-up, and whose trials of the
    task give the durations when no ``fitted`` file is given.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    method: str = "baseline-prob"
    task: Optional[str] = Field(default=None, description="built-in task or task file; default: the fitted file's")
    fitted: Optional[Path] = None
    model: Optional[Path] = None
    train_data: Optional[Path] = None
    exclude: tuple[str, ...] = Field(default=(), description="trials left out of the start-up fit")
    params: dict[str, Any] = Field(default_factory=dict, description="constructor (or load) parameters")

    @model_validator(mode="after")
    def _durations_from_somewhere(self) -> TrackerSpec:
        if self.fitted is None and self.train_data is None:
            raise ValueError("give 'fitted' (--fitted: a fitted-durations JSON) or 'train_data' (--train-data: a data folder to fit on)")
        if self.fitted is None and self.task is None:
            raise ValueError("with 'train_data' and no 'fitted' file, name the 'task' (--task)")
        return self

    def key(self) -> str:
        """Identifies the tracker to build: stations with equal specs share one fit."""
        return self.model_dump_json()


#: A key expression chunk that can match station names: a chunk wildcard, or name characters with single $* among them.
SELECT_PATTERN = r"\*\*?|(?:\$\*)?[A-Za-z0-9_]+(?:\$\*[A-Za-z0-9_]+)*(?:\$\*)?"


class StationConfig(BaseModel):
    """One station; its tracker is the service's default tracker, with the fields given here replaced."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(pattern=STATION_PATTERN)
    tracker: dict[str, Any] = Field(default_factory=dict)


class ZenohSettings(BaseModel):
    """How the service joins the Zenoh network: brokerless peer by default.

    ``scouting`` turns multicast scouting (finding peers on the local network) on or off;
    ``connect`` and ``listen`` are Zenoh endpoints such as ``tcp/127.0.0.1:7447``; ``config`` a
    Zenoh JSON5 configuration file that the other fields then amend.
    """

    model_config = ConfigDict(extra="forbid")

    mode: Literal["peer", "client", "router"] = "peer"
    connect: list[str] = []
    listen: list[str] = []
    scouting: bool = True
    config: Optional[Path] = None

    @field_validator("connect", "listen")
    @classmethod
    def _endpoints(cls, endpoints: list[str]) -> list[str]:
        for endpoint in endpoints:
            endpoint_port(endpoint)  # a ValueError if it is not PROTOCOL/ADDRESS with a port 0..65535
        return endpoints

    def zenoh_config(self):
        """The :class:`zenoh.Config` these settings describe."""
        import zenoh

        try:
            config = zenoh.Config.from_file(str(self.config)) if self.config else zenoh.Config()
            config.insert_json5("mode", json.dumps(self.mode))
            if self.connect:
                config.insert_json5("connect/endpoints", json.dumps(self.connect))
            if self.listen:
                config.insert_json5("listen/endpoints", json.dumps(self.listen))
            config.insert_json5("scouting/multicast/enabled", json.dumps(self.scouting))
        except zenoh.ZError as error:
            raise DataError(f"{self.config or 'zenoh options'}: invalid Zenoh configuration: {zenoh_problem(error)}") from error
        return config

    def open(self):
        """A Zenoh session with these settings; a one-line DataError if Zenoh refuses them (e.g. a port in use)."""
        import zenoh

        try:
            return zenoh.open(self.zenoh_config())
        except zenoh.ZError as error:
            raise DataError(f"cannot open a Zenoh session: {zenoh_problem(error)}") from error


class ServeConfig(BaseModel):
    """Everything ``stagetrack serve`` depends on."""

    model_config = ConfigDict(extra="forbid")

    zenoh: ZenohSettings = ZenohSettings()
    tracker: Optional[dict[str, Any]] = Field(default=None, description="default tracker of the stations")
    stations: list[StationConfig] = Field(min_length=1)
    select: str = Field(
        default="*",
        description="key expression (one chunk) of the stations this process serves, e.g. 'line_a$*'",
    )
    publish: Literal["change", "frame"] = Field(
        default="change", description="publish on every change of step, or after every observation"
    )
    rate_hz: float = Field(default=2.0, gt=0, le=100, description="every station's state is also published at this rate")
    stale_after_s: float = Field(default=2.0, gt=0, description="a station silent this long is reported stale")
    state_dir: Optional[Path] = Field(default=None, description="per-station snapshots: resume from them on start")
    dashboard: Optional[str] = Field(default=None, description="HOST:PORT of the web dashboard; None: no dashboard")
    ros: bool = Field(default=False, description="also publish /<station>/assembly_state on ROS 2")

    @field_validator("dashboard")
    @classmethod
    def _dashboard_address(cls, address: Optional[str]) -> Optional[str]:
        if address is not None:
            host_port(address)
        return address

    @field_validator("select")
    @classmethod
    def _one_chunk(cls, select: str) -> str:
        if not re.fullmatch(SELECT_PATTERN, select):
            raise ValueError("must be '*', '**' or a station name in which $* stands for any characters (e.g. 'line_a$*')")
        return select

    @model_validator(mode="after")
    def _unique_stations(self) -> ServeConfig:
        names = [s.name for s in self.stations]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValueError(f"station names must be unique; repeated: {repeated}")
        return self

    def tracker_spec(self, station: StationConfig) -> TrackerSpec:
        """The tracker of ``station``: the default tracker with the station's fields replaced.

        The default's :data:`TASK_FIELDS` are left out for a station that names another task.
        """
        default, note = self.tracker or {}, ""
        try:
            theirs = _other_task(station.tracker.get("task"), default)
            if theirs is not None:
                default = {k: v for k, v in default.items() if k not in TASK_FIELDS}
                note = f" (the default tracker's {' and '.join(TASK_FIELDS)} are of task {theirs!r}: not inherited)"
            return TrackerSpec.model_validate(default | station.tracker)
        except ValidationError as error:
            raise DataError(f"station {station.name}: invalid tracker: {describe_validation_error(error)}{note}") from error
        except DataError as error:
            raise DataError(f"station {station.name}: {error}") from error


def _other_task(task: Any, default: dict[str, Any]) -> Optional[str]:
    """The task of the default's task fields, if ``task`` (a station's own; None: not given) is another; else None."""
    # Not a string: TrackerSpec reports the field as it would without a default.
    if not isinstance(task, str) or all(default.get(field) is None for field in TASK_FIELDS):
        return None
    theirs = _task_of(default)
    return None if theirs is None or same_task(load_task(task).name, theirs) else theirs


def _task_of(tracker: dict[str, Any]) -> Optional[str]:
    """The name of a tracker's task: its ``task``, else its fitted file's (None: neither given)."""
    if tracker.get("task") is not None:
        return load_task(str(tracker["task"])).name
    if tracker.get("fitted") is not None:
        return FittedTask.load(str(tracker["fitted"])).task.name
    return None


def same_task(name: str, fitted_name: str) -> bool:
    """True when durations fitted for task ``fitted_name`` serve task ``name``.

    A synthetic task is the built-in task renamed (``synthetic_<task>``), with the same actions and
    steps: durations fitted on either serve both, so that a replayed synthetic trial can be tracked
    with a real run's fitted file and the other way round.
    """
    return name.removeprefix(SYNTHETIC_PREFIX) == fitted_name.removeprefix(SYNTHETIC_PREFIX)


def load_serve_config(path: Optional[Path], **overrides: Any) -> ServeConfig:
    """A service configuration from an optional YAML file, with command-line values taking precedence.

    ``overrides`` are top-level fields; ``tracker`` (a dict) updates the file's default tracker
    field by field, and ``zenoh`` the file's Zenoh settings.
    """
    raw = read_options(path)
    for section in ("tracker", "zenoh"):
        given = {k: v for k, v in (overrides.pop(section, None) or {}).items() if v not in (None, [], ())}
        if given:
            raw[section] = (raw.get(section) or {}) | given
    raw.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return ServeConfig.model_validate(raw)
    except ValidationError as error:
        raise DataError(f"{path or 'options'}: invalid service configuration: {describe_validation_error(error)}") from error
