"""Benchmark configuration: command-line options or a YAML file, validated by pydantic."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from stagetrack.errors import DataError
from stagetrack.splits import SplitKind
from stagetrack.task import describe_validation_error
from stagetrack.trackers import TRACKERS, parse_method

PAPER_METHODS = ["baseline", "baseline-prob", "hmm", "hmm-viterbi", "task-lstm", "action-lstm"]
#: Methods beyond the paper that every run includes by default.
NEW_METHODS = ["hsmm"]
TORCH_FREE_METHODS = [m for m in PAPER_METHODS + NEW_METHODS if "lstm" not in m]


def default_methods() -> list[str]:
    """Every method whose dependencies are installed."""
    try:
        import torch  # noqa: F401
    except ImportError:
        return TORCH_FREE_METHODS
    return PAPER_METHODS + NEW_METHODS


class BenchConfig(BaseModel):
    """Everything a benchmark run depends on; written to the run folder as ``config.json``."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["noise", "har"] = "noise"
    data: Path | None = Field(default=None, description="dataset folder; None = the synthetic default")
    tasks: list[str] | None = None
    split: SplitKind = "random"
    split_seeds: int = Field(default=1, ge=1)
    methods: list[str] = Field(default_factory=default_methods)
    method_params: dict[str, dict[str, Any]] = {}
    noise: list[float] = [0.0, 0.1, 0.2, 0.3, 0.5]
    seeds: int = Field(default=3, ge=1, description="noise seeds per noise level")
    predictions: str = "stgcn"
    soft: bool = Field(default=False, description="feed recognizer probability vectors instead of top-1")
    synthetic_trials: int = Field(default=40, ge=2)
    synthetic_seed: int = 0
    ha4m_split: str = "split1"
    models_dir: Path | None = None
    n_jobs: int = -1
    out: Path | None = Field(default=None, description="run folder; default runs/noise or runs/har-<predictions>")

    @field_validator("methods")
    @classmethod
    def _known_methods(cls, methods: list[str]) -> list[str]:
        unknown = [m for m in methods if not _known(m)]
        if unknown:
            raise ValueError(f"unknown methods {unknown}; expected some of {list(TRACKERS)}")
        return methods

    @model_validator(mode="after")
    def _default_out(self) -> BenchConfig:
        if self.out is None:
            self.out = Path("runs") / ("noise" if self.kind == "noise" else f"har-{self.predictions}")
        return self

    @field_validator("noise")
    @classmethod
    def _noise_levels(cls, levels: list[float]) -> list[float]:
        if not levels or any(not 0 <= p <= 1 for p in levels):
            raise ValueError("noise levels must be a non-empty list of numbers in [0, 1]")
        return levels


def _known(method: str) -> bool:
    """True for a registered method or a variant ``name[param=value,...]`` of one."""
    try:
        parse_method(method)
    except DataError:
        return False
    return True


def load_config(path: Path | None, **overrides: Any) -> BenchConfig:
    """A configuration from an optional YAML file, with command-line values taking precedence."""
    raw: dict[str, Any] = {}
    if path is not None:
        try:
            raw = yaml.safe_load(path.read_text()) or {}
        except OSError as error:
            raise DataError(f"{path}: cannot read configuration ({error.strerror})") from error
        except yaml.YAMLError as error:
            raise DataError(f"{path}: not valid YAML: {error}") from error
        if not isinstance(raw, dict):
            raise DataError(f"{path}: expected a mapping of option: value")
    raw.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return BenchConfig.model_validate(raw)
    except ValidationError as error:
        raise DataError(f"{path or 'options'}: invalid configuration: {describe_validation_error(error)}") from error
