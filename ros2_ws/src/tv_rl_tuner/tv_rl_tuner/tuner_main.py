"""Console script ``tv_tuner``: the tuner node (`tv_rl_tuner.node`) in a numba-free process.

The tuner runs one CIM step per control step, a few microseconds of arithmetic, so its kernels
run as plain Python (`tv_common.jit`, ``TV_JIT=python``): the process never imports numba or
torch, starts about 1 s sooner and holds ~130 MB less than with them. ``TV_JIT=numba`` in the
environment keeps the compiled kernels.
"""

from __future__ import annotations

import os


def configure_process() -> None:
    """Interpreted kernels for this process unless ``TV_JIT`` says otherwise; call it before
    any core module is imported."""
    os.environ.setdefault("TV_JIT", "python")


def main(argv: list[str] | None = None) -> int:
    """Set the kernel mode before any core is imported, then run the node."""
    configure_process()
    from tv_rl_tuner.node import main as node_main

    return node_main(argv)


if __name__ == "__main__":
    raise SystemExit(main())
