"""``njit`` for the small scalar kernels a node may run without numba.

numba costs a process about 0.8 s of start-up and 130 MB of memory (llvmlite, the CPU target
and, through ``numba.np.arraymath``, scipy.linalg) before its first kernel runs. The sim and the
controller need the compiled kernels; the tuner runs one CIM step per control step (a few
microseconds of arithmetic) and does not. Modules whose kernels a numba-free process may call
(`tv_controller.allocation`, `tv_controller.cim`, `tv_controller.friction`) decorate them with
this ``njit``:

- ``TV_JIT`` unset or ``numba`` (the default): numba's ``njit`` with the same arguments;
- ``TV_JIT=python``: the plain Python function (``numba`` is never imported); the kernels give
  the same floating-point results (IEEE operations and libm calls in the same order; tested in
  ``tests/tv_controller/test_interpreted_kernels.py``).

The choice is made when a kernel module is imported, once per process: a process sets
``TV_JIT`` before it imports any core (the ``tv_tuner`` console script does,
`tv_rl_tuner.tuner_main`); mixing modes in one process is not supported.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Any

#: environment variable that selects the kernel mode of a process
ENV = "TV_JIT"


def interpreted() -> bool:
    """True when this process runs the kernels as plain Python (``TV_JIT=python``)."""
    mode = os.environ.get(ENV, "numba")
    if mode not in ("numba", "python"):
        raise ValueError(f"{ENV}={mode!r}: expected 'numba' or 'python'")
    return mode == "python"


def njit(*args: Any, **kwargs: Any) -> Any:
    """``numba.njit`` (``@njit`` or ``@njit(cache=True)``), or the identity with ``TV_JIT=python``.

    In Python mode the function gets a ``py_func`` attribute (itself), as a numba dispatcher has.
    """
    if not interpreted():
        from numba import njit as numba_njit

        return numba_njit(*args, **kwargs)

    def identity(func: Callable[..., Any]) -> Callable[..., Any]:
        func.py_func = func  # type: ignore[attr-defined]
        return func

    if len(args) == 1 and callable(args[0]) and not kwargs:
        return identity(args[0])
    return identity


def without_scipy_linalg() -> None:
    """Keep numba from importing scipy.linalg in this process (a node's ``main`` calls it).

    numba's CPU target imports ``scipy.linalg.cython_blas`` when it starts, only to offer
    ``np.dot``/``np.linalg`` inside kernels: 0.2–0.4 s of start-up and 20 MB, and the node
    kernels (RK4, tyres, CIM, allocator: hand-written 4×4 Cholesky) use neither. After this
    call ``import scipy.linalg`` raises ImportError, which numba takes as "no BLAS". Without
    effect when scipy.linalg is already imported.
    """
    sys.modules.setdefault("scipy.linalg", None)  # type: ignore[arg-type]
