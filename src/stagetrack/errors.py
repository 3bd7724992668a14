"""The one exception type for bad input: its message names the file, the field and what was expected."""


class DataError(ValueError):
    """Input that stagetrack cannot use; the message says where and why."""
