"""Parameter set loading and validation (SPEC.md §3 table)."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from tv_sim import params as pm
from tv_sim.params import SimConfig, VehicleParams, load_params, validate_mu


def test_paper_set_has_spec_values() -> None:
    p = load_params("paper")
    assert p == VehicleParams()
    assert (p.m, p.iz, p.r_eff, p.lf, p.lr, p.tf, p.tr) == (1360, 2050, 0.3, 1.43, 1.21, 1.5, 1.5)
    tyres = (p.b_f, p.b_r, p.c_shape, p.e_curv, p.lambda_f, p.lambda_r)
    assert tyres == (12, 14, 1.3, -0.5, 0.85, 1)
    assert (p.tau_m, p.t_max, p.rho, p.cd_a, p.c_rr, p.steering_ratio) == (
        0.02,
        1000,
        1.2,
        0.7,
        0.015,
        16,
    )
    assert p.g == 9.81 and p.v_min == 1.0
    assert p.wheelbase == pytest.approx(2.64)
    # normal loads sum to the weight and balance the pitch moment about the C.G.
    assert p.fz.sum() == pytest.approx(p.m * p.g)
    assert np.sum(p.fz * p.x_pos) == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(p.y_pos, [0.75, -0.75, 0.75, -0.75])
    # SPEC §3: B C F_z ≈ 48 kN/rad front, 66 kN/rad rear (μ = 1, λ = 1)
    c = p.cornering_stiffness(with_lambda=False)
    assert c[0] == pytest.approx(47.7e3, rel=0.01) and c[2] == pytest.approx(65.8e3, rel=0.01)


def test_as_array_index_constants() -> None:
    p = VehicleParams(m=1500.0, v_min=0.5, tau_m=0.03, lambda_r=0.9)
    a = p.as_array()
    assert a.shape == (pm.N_PARAMS,) and a.dtype == np.float64
    assert a[pm.P_M] == 1500.0 and a[pm.P_VMIN] == 0.5
    assert a[pm.P_TAUM] == 0.03 and a[pm.P_LAMR] == 0.9
    assert a[pm.P_SR] == 16.0 and a[pm.P_CDA] == 0.7 and a[pm.P_E] == -0.5


# The flat layout written out independently: index constant -> VehicleParams field.
LAYOUT = {
    "P_M": "m", "P_IZ": "iz", "P_REFF": "r_eff", "P_LF": "lf", "P_LR": "lr", "P_TF": "tf",
    "P_TR": "tr", "P_BF": "b_f", "P_BR": "b_r", "P_C": "c_shape", "P_E": "e_curv",
    "P_LAMF": "lambda_f", "P_LAMR": "lambda_r", "P_TAUM": "tau_m", "P_TMAX": "t_max",
    "P_RHO": "rho", "P_CDA": "cd_a", "P_CRR": "c_rr", "P_G": "g", "P_SR": "steering_ratio",
    "P_VMIN": "v_min",
}  # fmt: skip


def test_flat_layout_matches_dataclass_fields_one_by_one() -> None:
    """Every entry of as_array() / params_array() is its dataclass field (name and value), and
    every P_* constant points at the field it names."""
    base = VehicleParams()
    names = [f.name for f in fields(VehicleParams)]
    # distinct, valid values, so that a swapped pair of entries cannot pass
    p = base.replace(**{n: getattr(base, n) * (1.0 + 0.01 * (i + 1)) for i, n in enumerate(names)})
    values = [getattr(p, n) for n in names]
    assert len(set(values)) == len(names) == pm.N_PARAMS
    for a in (p.as_array(), pm.params_array(p), pm.params_array(p.as_array())):
        assert a.shape == (pm.N_PARAMS,) and a.dtype == np.float64
        for i, name in enumerate(names):
            assert a[i] == getattr(p, name), name
    consts = {k: v for k, v in vars(pm).items() if k.startswith("P_") and isinstance(v, int)}
    assert consts.keys() == LAYOUT.keys()
    assert sorted(consts.values()) == list(range(pm.N_PARAMS))
    for const, name in LAYOUT.items():
        assert names[consts[const]] == name, const
        assert p.as_array()[consts[const]] == getattr(p, name), const
    with pytest.raises(ValueError, match="shape"):
        pm.params_array(np.zeros(pm.N_PARAMS - 1))


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("m", 0.0),
        ("m", -1.0),
        ("iz", 0.0),
        ("lf", -1.43),
        ("lr", 0.0),
        ("tau_m", -0.01),
        ("t_max", 0.0),
        ("r_eff", float("nan")),
        ("c_shape", 2.5),
        ("e_curv", 1.5),
        ("lambda_f", 0.0),
        ("cd_a", -0.1),
        ("v_min", 0.0),
        ("g", "9.81"),
        ("m", True),
    ],
)
def test_invalid_parameter_names_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=rf"VehicleParams\.{field} "):
        VehicleParams(**{field: value})


def test_params_are_frozen() -> None:
    p = VehicleParams()
    with pytest.raises(AttributeError):
        p.m = 1.0  # type: ignore[misc]


def test_user_yaml(tmp_path: Path) -> None:
    f = tmp_path / "car.yaml"
    f.write_text("name: test\nm: 1500\nlambda_f: 1.0\n")
    p = load_params(str(f))
    assert p.m == 1500.0 and p.lambda_f == 1.0 and p.lr == 1.21  # rest default
    f.write_text("m: 1500\nmass_typo: 3\n")
    with pytest.raises(ValueError, match="mass_typo"):
        load_params(f)
    f.write_text("m: -5\n")
    with pytest.raises(ValueError, match=r"car\.yaml.*VehicleParams\.m "):
        load_params(f)
    f.write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match="mapping"):
        load_params(f)
    with pytest.raises(FileNotFoundError, match="missing.yaml"):
        load_params(tmp_path / "missing.yaml")
    with pytest.raises(ValueError, match="unknown vehicle parameter set 'nosuch'"):
        load_params("nosuch")


@pytest.mark.parametrize("mu", [0.0, -0.2, 1.51, float("nan"), float("inf")])
def test_mu_out_of_range(mu: float) -> None:
    with pytest.raises(ValueError, match="mu"):
        validate_mu(mu)
    with pytest.raises(ValueError, match="mu"):
        validate_mu(np.array([0.5, mu]))


def test_mu_in_range() -> None:
    assert validate_mu(1.5) == 1.5
    np.testing.assert_array_equal(validate_mu([0.3, 1.0]), [0.3, 1.0])


def test_sim_config() -> None:
    c = SimConfig()
    assert (c.substeps, c.control_steps_per_agent) == (10, 50)
    assert SimConfig(dt_physics=5e-4, dt_control=0.02, dt_agent=0.5).substeps == 40
    with pytest.raises(ValueError, match="dt_control"):
        SimConfig(dt_control=0.0105)
    with pytest.raises(ValueError, match="dt_control"):
        SimConfig(dt_physics=1e-2, dt_control=1e-3)
    with pytest.raises(ValueError, match="dt_agent"):
        SimConfig(dt_agent=0.505)
    with pytest.raises(ValueError, match="dt_physics"):
        SimConfig(dt_physics=0.0)
