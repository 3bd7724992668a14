"""The files a user writes (tasks, configurations, parameters): UTF-8 text, and YAML read safely with a
key at most once per mapping; every failure is one line naming the file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from stagetrack.errors import DataError


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, but a mapping that names a key twice is an error (PyYAML keeps the last)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(None, None, f"key {key!r} appears twice", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep)


def load_yaml(text: str) -> Any:
    """The document in ``text``; a :class:`yaml.YAMLError` for bad syntax or a repeated key."""
    return yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass


def yaml_problem(error: yaml.YAMLError) -> str:
    """A YAML parser's error on one line: where (line and column, counted from 1) and what is wrong."""
    mark = getattr(error, "problem_mark", None)
    problem = getattr(error, "problem", None) or str(error).splitlines()[0]
    return problem if mark is None else f"line {mark.line + 1}, column {mark.column + 1}: {problem}"


def read_text(path: Path, what: str) -> str:
    """A file's UTF-8 text; ``what`` says what the file should be, for the one-line DataError."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError as error:
        raise DataError(f"{path}: cannot read {what} ({error.strerror})") from error
    except UnicodeDecodeError as error:
        raise DataError(f"{path}: not UTF-8 text (byte {error.start})") from None


def read_yaml(path: Path, what: str) -> Any:
    """The document of a YAML file (see :func:`read_text`); bad syntax or a repeated key is a one-line DataError."""
    try:
        return load_yaml(read_text(path, what))
    except yaml.YAMLError as error:
        raise DataError(f"{path}: not valid YAML: {yaml_problem(error)}") from None
