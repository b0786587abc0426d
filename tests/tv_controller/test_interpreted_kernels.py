"""The kernels a numba-free process runs as plain Python (`tv_common.jit`, ``TV_JIT=python``:
the tuner node) give the numba kernels' results bit for bit: C.G. forces and both CIMs, the
envelope's friction estimate followed over a sequence of steps."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

_SCRIPT = """
import json, sys
import numpy as np
from tv_controller.allocation import cg_forces
from tv_controller.cim import CommandInterpreter
from tv_controller.params import controller_array, load_controller_params
from tv_sim.params import load_params

preset, out = sys.argv[1], sys.argv[2]
rng = np.random.default_rng(3)
c = controller_array(load_params("paper"), load_controller_params(preset), 0.01)
cim = CommandInterpreter(c)
rows = []
for _ in range(400):
    fx, fy = rng.normal(0, 2000, 4), rng.normal(0, 3000, 4)
    delta, vx, vy, r = rng.normal(0, 0.08), rng.uniform(5, 40), rng.normal(0, 1), rng.normal(0, 0.4)
    tff, t_act = rng.normal(0, 300, 4), rng.normal(0, 500, 4)
    actual = cg_forces(fx, fy, delta, c)
    peek, rd_peek = cim.peek(delta, tff, vx, vy, r, actual, t_act)
    desired, rd = cim.step(delta, tff, vx, vy, r, actual, t_act)
    rows.append([*actual, *peek, rd_peek, *desired, rd, cim.mu_hat])
np.save(out, np.array(rows))
print(json.dumps(sorted(m for m in sys.modules if m.split(".")[0] in ("numba", "torch"))))
"""


def _run(tmp_path: Path, preset: str, mode: str) -> tuple[np.ndarray, list[str]]:
    out = tmp_path / f"{preset}-{mode}.npy"
    env = {**os.environ, "TV_JIT": mode}
    res = subprocess.run([sys.executable, "-c", _SCRIPT, preset, str(out)], env=env,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    return np.load(out), json.loads(res.stdout.splitlines()[-1])


@pytest.mark.parametrize("preset", ["paper", "envelope"])
def test_interpreted_kernels_equal_numba_bit_for_bit(tmp_path: Path, preset: str) -> None:
    compiled, modules_nb = _run(tmp_path, preset, "numba")
    interpreted, modules_py = _run(tmp_path, preset, "python")
    assert "numba" in modules_nb
    assert modules_py == [], "TV_JIT=python must not import numba or torch"
    if preset == "envelope":  # the estimate moved: the bisection and its branches ran
        assert np.ptp(compiled[:, -1]) > 0.05
    np.testing.assert_array_equal(interpreted, compiled)


def test_bad_mode_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    from tv_common import jit

    monkeypatch.setenv(jit.ENV, "fast")
    with pytest.raises(ValueError, match="TV_JIT"):
        jit.interpreted()
