"""ControllerParams validation, YAML presets and W_df validation."""

from __future__ import annotations

import numpy as np
import pytest

from tv_controller.params import ControllerParams, load_controller_params, validate_w_df


def test_validate_w_df_clips_and_reports():
    w, n = validate_w_df([10.0, 100.0, 2000.0, 1000.0])
    np.testing.assert_array_equal(w, [40.0, 100.0, 1000.0, 1000.0])
    assert n == 2
    w, n = validate_w_df(np.full(4, 100.0))
    assert n == 0 and w.dtype == np.float64


@pytest.mark.parametrize(
    "bad",
    [[np.nan, 100, 100, 100], [np.inf, 100, 100, 100], [100, 100, 100], [100] * 5, 100.0, "x"],
)
def test_validate_w_df_rejects(bad):
    with pytest.raises(ValueError):
        validate_w_df(bad)


def test_presets_load():
    assert load_controller_params("default") == ControllerParams()
    assert load_controller_params("paper") == ControllerParams()
    p = load_controller_params("paper_16k")
    assert p.reference == "paper" and p.c_alpha_paper == 16000.0


def test_params_validation(tmp_path):
    with pytest.raises(ValueError):
        ControllerParams(w_e=(0.4, 0.02))
    with pytest.raises(ValueError):
        ControllerParams(w_df_manual=(10.0, 100.0, 100.0, 100.0))
    with pytest.raises(ValueError):
        ControllerParams(reference="bogus")
    with pytest.raises(ValueError):
        ControllerParams(tau_r=float("nan"))
    f = tmp_path / "c.yaml"
    f.write_text("tau_r: 0.2\nbogus: 1\n")
    with pytest.raises(ValueError, match="bogus"):
        load_controller_params(f)
    f.write_text("tau_r: 0.2\n")
    assert load_controller_params(f).tau_r == 0.2
