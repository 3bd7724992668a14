"""The one exception type for bad input: its message names the file, the field and what was expected."""


class DataError(ValueError):
    """Input that stagetrack cannot use; the message says where and why."""


def yaml_problem(error: Exception) -> str:
    """A YAML parser's error on one line: where (line and column, counted from 1) and what is wrong."""
    mark = getattr(error, "problem_mark", None)
    problem = getattr(error, "problem", None) or str(error).splitlines()[0]
    return problem if mark is None else f"line {mark.line + 1}, column {mark.column + 1}: {problem}"
