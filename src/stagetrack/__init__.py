"""stagetrack: which step of an assembly a worker is at, online, from action recognition."""

import os
import platform

#: The CPU kernels of torch (ATen), of its LSTM (oneDNN) and of its BLAS (MKL), pinned to AVX2 on
#: x86-64. The same training on the same data gave other networks on an AVX-512 host than on an
#: AVX2 one (float sums taken in another order, which training amplifies); pinned, a network is the
#: same wherever it is trained. Any of these variables set before stagetrack is imported wins.
PINNED_KERNELS = {"ATEN_CPU_CAPABILITY": "avx2", "ONEDNN_MAX_CPU_ISA": "AVX2", "MKL_ENABLE_INSTRUCTIONS": "AVX2"}


def _pin_kernels() -> None:
    # Before torch runs any operation: it reads them once, on its first.
    if platform.machine().lower() in ("x86_64", "amd64"):
        for variable, value in PINNED_KERNELS.items():
            os.environ.setdefault(variable, value)


_pin_kernels()

from stagetrack.errors import DataError  # noqa: E402 - imported after the kernels are pinned
from stagetrack.task import Task, builtin_tasks, load_task  # noqa: E402
from stagetrack.trial import Trial  # noqa: E402

__all__ = ["PINNED_KERNELS", "DataError", "Task", "Trial", "builtin_tasks", "load_task"]
__version__ = "0.1.0"
