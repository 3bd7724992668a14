"""The rule trackers' reading of a soft observation: its most probable action, checked, in one compiled call.

A rule tracker's soft update is about a microsecond of Python, so its input check (the vector's
length, no NaN or infinity) cannot be a few more numpy calls: each costs about 100 ns. Compiled
with numba, the test is a loop beside ``argmax``, and a failed one raises, so that the caller
pays no comparison for a valid vector.

What numba costs: its import (about 0.2 s, with the rule trackers' module), about 0.2 s more at
the first soft vector of a process, and a compilation (up to a second) the first time a dtype,
memory layout or read-only array is seen, once per user: the compiled code is cached on disk,
beside this file or in the user's cache folder (``NUMBA_CACHE_DIR`` chooses another).
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: The dtypes numba compiles the function for: native bools, integers and 32/64-bit floats. For
#: any other (float16, big-endian, object) it tries, and fails, on every call.
COMPILED_DTYPES = frozenset(map(np.dtype, "?bhilqBHILQfd"))


def _most_probable_action(vector, n_actions: int) -> int:
    """The index of ``vector``'s largest value; ValueError unless it is ``n_actions`` finite numbers."""
    if vector.ndim != 1 or vector.shape[0] != n_actions:
        raise ValueError("not a vector of the task's size")
    for value in vector.flat:
        if not math.isfinite(value):
            raise ValueError("not finite")
    return vector.argmax()


try:
    most_probable_action = numba.njit(cache=True)(_most_probable_action)
except RuntimeError:  # nowhere writable to cache it (a read-only installation, no writable home)
    most_probable_action = numba.njit(_most_probable_action)
