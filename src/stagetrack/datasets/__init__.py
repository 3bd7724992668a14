"""Readers of the real datasets: a folder in (:func:`open_data`, resolved once), trials of the built-in tasks out."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from stagetrack.datasets.folder import DataFolder, RecognizerFiles, open_data
from stagetrack.trial import Trial

__all__ = ["DataFolder", "RecognizerFiles", "load_dataset", "open_data"]


def load_dataset(
    path: str | Path,
    tasks: Sequence[str] | None = None,
    ha4m_split: str | None = "split1",
    with_skeleton: bool = False,
) -> list[Trial]:
    """The trials of the built-in tasks (or only those named in ``tasks``) found at ``path``."""
    return open_data(path).trials(tasks, ha4m_split=ha4m_split, with_skeleton=with_skeleton)
