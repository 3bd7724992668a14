"""The rule trackers' reading of a soft observation: its most probable action, checked, in one compiled call.

A rule tracker's soft update is about a microsecond of Python, so its input check (the vector's
length, no NaN or infinity) cannot be a few more numpy calls: each costs about 100 ns. Compiled
with numba, the test is a loop beside ``argmax``, and a failed one raises, so that the caller
pays no comparison for a valid vector. The first soft vector of a process pays numba's start:
about a second when it compiles, once per installation and dtype (the compiled code is cached on
disk), a quarter of a second after.
"""

from __future__ import annotations

import math

import numba


@numba.njit(cache=True)
def most_probable_action(vector, n_actions: int) -> int:
    """The index of ``vector``'s largest value; ValueError unless it is ``n_actions`` finite numbers."""
    if vector.ndim != 1 or vector.shape[0] != n_actions:
        raise ValueError("not a vector of the task's size")
    for value in vector.flat:
        if not math.isfinite(value):
            raise ValueError("not finite")
    return vector.argmax()
