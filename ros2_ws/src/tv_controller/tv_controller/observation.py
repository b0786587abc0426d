"""The agent's observation layout (SPEC §5), in a module without numba so that a numba-free
process (the tuner node, `tv_common.jit`) can use it: s = [e_x, e_y, e_Mz, vx, vy, ψ, r, X, Y],
the C.G. force error of the control step and the first six plant states, SI units."""

from __future__ import annotations

#: the observation of the agent (SPEC §5): force error and the first six states, SI
OBS_NAMES = ("e_x", "e_y", "e_Mz", "vx", "vy", "psi", "r", "X", "Y")
N_OBS = len(OBS_NAMES)
