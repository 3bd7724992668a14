"""Configuration of ``stagetrack serve``: command-line flags or a YAML file, validated by pydantic.

A YAML file holds the Zenoh settings, the service settings, a default tracker and the stations;
a station may override any field of the tracker::

    zenoh: {mode: peer, listen: ["tcp/127.0.0.1:7447"]}
    rate_hz: 2
    state_dir: runs/live/state
    tracker: {method: baseline-prob, fitted: runs/real/noise/fitted/lack_side_table__split0.json}
    stations:
      - name: cell_1
      - name: cell_2
        tracker: {method: hmm, task: lack_tv_bench, train_data: ../shared/data}
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal, Optional

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from stagetrack.config import read_options
from stagetrack.errors import DataError
from stagetrack.live.schema import STATION_PATTERN
from stagetrack.task import describe_validation_error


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
            raise ValueError("give 'fitted' (a fitted-durations JSON) or 'train_data' (a data folder to fit on)")
        if self.fitted is None and self.task is None:
            raise ValueError("with 'train_data' and no 'fitted' file, name the 'task'")
        return self

    def key(self) -> str:
        """Identifies the tracker to build: stations with equal specs share one fit."""
        return self.model_dump_json()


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
            raise DataError(f"{self.config or 'zenoh options'}: invalid Zenoh configuration: {error}") from error
        return config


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

    @model_validator(mode="after")
    def _unique_stations(self) -> ServeConfig:
        names = [s.name for s in self.stations]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValueError(f"station names must be unique; repeated: {repeated}")
        return self

    def tracker_spec(self, station: StationConfig) -> TrackerSpec:
        """The tracker of ``station``: the default tracker with the station's fields replaced."""
        try:
            return TrackerSpec.model_validate((self.tracker or {}) | station.tracker)
        except ValidationError as error:
            raise DataError(f"station {station.name}: invalid tracker: {describe_validation_error(error)}") from error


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
