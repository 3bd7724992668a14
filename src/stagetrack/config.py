"""Benchmark configuration: command-line options or a YAML file, validated by pydantic."""

from __future__ import annotations

import difflib
import os
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictInt, ValidationError, field_validator, model_validator

from stagetrack.errors import DataError
from stagetrack.splits import SplitKind
from stagetrack.task import OutsideClasses
from stagetrack.trackers import TRACKERS, check_params, parse_method
from stagetrack.yaml_files import read_yaml

PAPER_METHODS = ["baseline", "baseline-prob", "hmm", "hmm-viterbi", "task-lstm", "action-lstm"]
#: Methods of stagetrack's own, beyond the paper's; the tables list them after the paper's.
OWN_METHODS = ["hsmm", "trial-lstm"]
TORCH_FREE_METHODS = [m for m in PAPER_METHODS + OWN_METHODS if "lstm" not in m]


#: Where networks are saved and found again when no models folder is given (relative to the working folder).
DEFAULT_MODELS_DIR = Path("runs/models")
#: Noise seeds per level by default: 3 on real data; 1 on the synthetic demo, which keeps
#: ``make reproduce`` to a few minutes (its trials are random draws themselves).
REAL_SEEDS, SYNTHETIC_SEEDS = 3, 1
#: Command-line flags of the fields whose flag is not ``--`` + the field name with dashes.
FLAGS = {"n_jobs": "--jobs", "models_dir": "--models"}


def default_jobs() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def default_methods() -> list[str]:
    """Every method whose dependencies are installed."""
    try:
        import torch  # noqa: F401
    except ImportError:
        return TORCH_FREE_METHODS
    return PAPER_METHODS + OWN_METHODS


class BenchConfig(BaseModel):
    """Everything a benchmark run depends on; written to the run folder as ``config.json``."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["noise", "har"] = "noise"
    data: Path | None = Field(default=None, description="dataset folder; None = the synthetic default")
    tasks: list[str] | None = Field(default=None, min_length=1)
    split: SplitKind = "random"
    split_seeds: StrictInt = Field(default=1, ge=1)
    methods: list[str] = Field(default_factory=default_methods)
    method_params: dict[str, dict[str, Any]] = {}
    noise: list[float] = [0.0, 0.1, 0.2, 0.3, 0.5]
    seeds: StrictInt | None = Field(
        default=None, ge=1, description=f"noise seeds per noise level; default {REAL_SEEDS}, or {SYNTHETIC_SEEDS} on synthetic trials"
    )
    predictions: str = "stgcn"
    soft: bool = Field(default=False, description="feed recognizer probability vectors instead of top-1")
    outside_classes: OutsideClasses = Field(
        default="drop", description="soft input: leave out the recognizer's classes outside the task, or count them as null"
    )
    synthetic_trials: StrictInt = Field(default=15, ge=2, description="synthetic trials per task (as many as the real Lack tasks have)")
    synthetic_seed: StrictInt = Field(default=0, ge=0, description="seed of the synthetic trials")
    ha4m_split: str = "split1"
    models_dir: Path | None = Field(
        default=DEFAULT_MODELS_DIR, description="saved networks: loaded when trained on the same data and parameters; None: always train"
    )
    n_jobs: StrictInt = Field(default_factory=default_jobs, ge=1, description="worker processes")
    scheduler: str | None = Field(default=None, description="Dask scheduler address; None: local processes")
    out: Path | None = Field(
        default=None, description="run folder; default runs/noise, runs/har-<predictions>, runs/synthetic-noise"
    )

    @field_validator("data")
    @classmethod
    def _existing_folder(cls, path: Path | None) -> Path | None:
        # Checked here, not when the data is read, so that the error names the file and field.
        if path is not None and (problem := folder_problem(path)):
            raise ValueError(problem)
        return path

    @field_validator("methods")
    @classmethod
    def _known_methods(cls, methods: list[str]) -> list[str]:
        unknown = [m for m in methods if not _known(m)]
        if unknown:
            named = ", ".join(m + (" (its bracket is not closed)" if m.count("[") > m.count("]") else "") for m in unknown)
            raise ValueError(f"unknown method(s) {named}; expected some of {', '.join(TRACKERS)}")
        if not methods:
            raise ValueError(f"no method given; expected some of {', '.join(TRACKERS)}")
        repeated = sorted({m for m in methods if methods.count(m) > 1})
        if repeated:
            raise ValueError(f"{', '.join(repeated)} named more than once")
        for method in methods:
            check_params(method, parse_method(method)[1])
        return methods

    @model_validator(mode="after")
    def _params_of_methods_that_run(self) -> BenchConfig:
        unknown = sorted(set(self.method_params) - set(self.methods))
        if unknown:
            raise ValueError(f"method_params names {', '.join(unknown)}, not among the run's methods ({', '.join(self.methods)})")
        for method, params in self.method_params.items():
            check_params(method, parse_method(method)[1] | params)
        return self

    @model_validator(mode="after")
    def _defaults_that_depend_on_the_data(self) -> BenchConfig:
        if self.seeds is None:
            self.seeds = REAL_SEEDS if self.data is not None else SYNTHETIC_SEEDS
        if self.out is None:
            # A folder of predictions (predictions/ours) names the run by its last part, not a nested folder.
            name = "noise" if self.kind == "noise" else f"har-{Path(self.predictions).name}"
            self.out = Path("runs") / (name if self.data is not None else f"synthetic-{name}")
        return self

    @field_validator("noise")
    @classmethod
    def _noise_levels(cls, levels: list[float]) -> list[float]:
        outside = [p for p in levels if not 0 <= p <= 1]
        if not levels or outside:
            raise ValueError(f"noise levels must lie in [0, 1], got {', '.join(map(str, outside)) or 'none'}")
        return levels


def _known(method: str) -> bool:
    """True for a registered method or a variant ``name[param=value,...]`` of one."""
    try:
        parse_method(method)
    except DataError:
        return False
    return True


def read_options(path: Path | None) -> dict[str, Any]:
    """The options of a YAML configuration file ({} for None); a one-line DataError if it is not a mapping."""
    raw: dict[str, Any] = {}
    if path is not None:
        raw = read_yaml(path, "configuration") or {}
        if not isinstance(raw, dict):
            raise DataError(f"{path}: expected a mapping of option: value")
    return raw


def load_config(path: Path | None, **overrides: Any) -> BenchConfig:
    """A configuration from an optional YAML file, with command-line values taking precedence.

    An invalid value is a :class:`DataError` naming the flag it came from (``--jobs must be ≥ 1``)
    or the file and field.
    """
    raw = read_options(path)
    if "kind" in raw:
        raise DataError(f"{path}: kind: set by the command (bench noise, bench har), not by a configuration file")
    given = {k: v for k, v in overrides.items() if v is not None}
    raw.update(given)
    try:
        return BenchConfig.model_validate(raw)
    except ValidationError as error:
        raise DataError("; ".join(_problem(e, path, given) for e in error.errors())) from error


def folder_problem(path: Path) -> str | None:
    """Why ``path`` is not a folder to read data from (it does not exist, or is a file); None if it is one."""
    if path.is_dir():
        return None
    return f"folder {path} does not exist" if not path.exists() else f"{path} is not a folder"


def _problem(error: dict[str, Any], path: Path | None, given: dict[str, Any]) -> str:
    """One validation error, named by the flag or by the file and field it came from."""
    field = str(error["loc"][0]) if error["loc"] else ""
    where = ".".join(str(p) for p in error["loc"])
    if field in given or path is None:
        name = FLAGS.get(field, "--" + field.replace("_", "-")) + where[len(field):]
    else:
        name = f"{path}: {where or '(top level)'}"
    if error["type"] == "value_error":
        return f"{name}: {error['msg'].removeprefix('Value error, ')}"
    if error["type"] == "extra_forbidden":
        return f"{name}: unknown option{_did_you_mean(field)} (expected some of {', '.join(BenchConfig.model_fields)})"
    if error["type"] == "greater_than_equal":
        problem = f"must be ≥ {error['ctx']['ge']}"
    elif error["type"] == "too_short":
        problem = f"must hold at least {error['ctx']['min_length']} value (got none)"
    elif error["type"] == "list_type":
        example = error["input"] if isinstance(error["input"], (int, float, str)) else "..."
        problem = f"must be a list, e.g. [{example}]"
    else:
        problem = error["msg"].replace("Input should be", "must be")
    shown = error.get("input")
    return f"{name} {problem}" + (f" (got {shown!r})" if isinstance(shown, (int, float, str)) else "")


def _did_you_mean(key: str) -> str:
    """A hint for an unknown option: the field a flag's spelling (``jobs``, ``split-seeds``) or a near miss stands for."""
    by_flag = {flag.removeprefix("--"): field for field, flag in FLAGS.items()}
    spelled = by_flag.get(key.replace("_", "-")) or key.replace("-", "_")
    fields = [f for f in BenchConfig.model_fields if f != "kind"]
    close = [spelled] if spelled in fields else difflib.get_close_matches(spelled, fields, n=1, cutoff=0.75)
    return f", did you mean {close[0]}?" if close else ""
