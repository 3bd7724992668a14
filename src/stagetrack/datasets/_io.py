"""File access shared by the dataset readers: every failure becomes a DataError naming the file."""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

import numpy as np

from stagetrack.errors import DataError


def read_text(path: Path, what: str) -> str:
    """The text of a file; ``what`` says what the file should be, for the error message."""
    try:
        return Path(path).read_text()
    except (OSError, UnicodeDecodeError) as error:
        reason = error.strerror if isinstance(error, OSError) else "not a text file"
        raise DataError(f"{path}: cannot read {what} ({reason})") from error


def load_array(path: Path, what: str):
    """An ``.npy`` array or an ``.npz`` archive (lazily loaded), without pickles."""
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile) as error:
        raise DataError(f"{path}: cannot read {what} ({error})") from error


def frame_order(path: Path) -> tuple[int, str]:
    """Sort key of per-frame files: the last number in the name (then the name)."""
    numbers = re.findall(r"\d+", Path(path).stem)
    return (int(numbers[-1]) if numbers else -1, Path(path).name)
