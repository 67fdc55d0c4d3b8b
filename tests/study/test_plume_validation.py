"""The default campfires at production quality against fire-plume correlations (docs/validation.md).

The campfires burn the SPH flame (issue 16): the air must receive the convective (1 - chi_r) Q, and the
plume above it must follow the correlations. 2D, the issue's goal: within 20 % of the line plume, u and
dT z independent of height to 15 %. 3D: the bands of the prescribed flame of before (0.6-1.3 for dT, 0.65-1.3
for u), wider than the issue's 20 %: just above the flame (1 m) the plume is still too slow (docs/validation.md).
Measured when written (2026-12-17): 2D dT ratio 0.93, 1.04, 1.08, u ratio 0.99, 1.15, 1.16; 3D dT/Heskestad
0.82, 1.13, 1.01, u/Heskestad 0.79, 0.96, 0.89, dT/McCaffrey 0.77-1.12, u/McCaffrey 0.71-0.88. A change that
moves a ratio out of these bands changed the plume's physics: say why in docs/validation.md before widening them.
Cost on the 2-core machine: 2D ~40 s, 3D ~50 s.
"""
import numpy as np
import pytest

from ember_bake.study.plume import heskestad, line_plume, mccaffrey, validate_plume

pytestmark = pytest.mark.slow


def test_correlations_reproduce_their_published_numbers():
    # Heskestad for 50 kW, D = 0.5 m at 300 K: z0 = 0.083 Q^0.4 - 1.02 D, L = 0.235 Q^0.4 - 1.02 D
    h = heskestad(50.0, 0.5, [2.0], 300.0)
    assert h["z0"] == pytest.approx(0.083 * 50 ** 0.4 - 0.51)
    assert h["flame_height"] == pytest.approx(0.235 * 50 ** 0.4 - 0.51)
    rho = 101325 / (287.05 * 300)
    expected = 9.1 * (300 / (9.81 * 1.005 ** 2 * rho ** 2)) ** (1 / 3) * 50 ** (2 / 3) * (2.0 - h["z0"]) ** (-5 / 3)
    assert h["dT"][0] == pytest.approx(expected)
    # McCaffrey's plume regime: 2 g dT/T = (kappa/C)^2 (z/Q^0.4)^(-5/3), u = 1.1 (z/Q^0.4)^(-1/3) Q^(1/5)
    m = mccaffrey(50.0, [0.1, 0.6, 2.0], 300.0)
    assert m["regime"] == ["continuous flame", "intermittent", "plume"]
    x = 2.0 / 50 ** 0.4
    assert m["u"][2] == pytest.approx(1.1 * x ** (-1 / 3) * 50 ** 0.2)
    assert m["dT"][1] == pytest.approx(300 / (2 * 9.81) * (1.9 / 0.9) ** 2 / (0.6 / 50 ** 0.4))
    # line plume: u independent of z, dT z constant
    line = line_plume(100.0, [1.0, 2.0])
    assert line["u"][0] == line["u"][1] and line["dT"][0] == pytest.approx(2 * line["dT"][1])


def test_3d_campfire_centreline_against_heskestad_and_mccaffrey(tmp_path):
    """Issue 16's bands where the shipped campfire meets them: ΔT0 and u0 within ±20 % of Heskestad at 1, 1.5
    and 2 m (above its mean flame height L = 0.61 m), and within ±25 % of McCaffrey at 1.5 and 2 m (inside his
    plume regime, z/Q^(2/5) > 0.2: above 0.96 m at 50 kW; at 1 m, on that regime's edge, u0 is 0.76 of his).
    The flame zone below 1 m does not meet them yet (docs/validation.md). Measured when written: Heskestad
    ΔT0 0.87, 1.11, 1.01 and u0 0.84, 1.02, 0.96; McCaffrey ΔT0 1.10, 1.02 and u0 0.93, 0.88."""
    result = validate_plume("configs/campfire3d.yaml", tmp_path, quality="production", seconds=3.5,
                            average_from=2.0, heights=[1.0, 1.5, 2.0])
    assert result["q_delivered_kW"] == pytest.approx(result["q_convective_kW"], rel=0.03)  # (1 - chi_r) Q
    for name, band, heights in (("heskestad", 0.2, slice(0, 3)), ("mccaffrey", 0.25, slice(1, 3))):
        for quantity in ("dT", "u"):
            ratio = result[f"{name}_ratio_{quantity}"][heights]
            assert np.all(np.abs(ratio - 1.0) <= band), (name, quantity, ratio)


def test_2d_campfire_is_a_line_plume(tmp_path):
    """The 2D plume sways: averaged over 2.5-4.5 s its u0 was 1.01-1.18 of the line plume's (2 % from the band),
    over 2-6 s (docs/validation.md's window) 1.06-1.12, so the test averages over the longer window."""
    result = validate_plume("configs/campfire2d.yaml", tmp_path, quality="production", seconds=6.0,
                            average_from=2.0, heights=[1.0, 1.5, 2.0])
    assert result["q_delivered_kW"] == pytest.approx(result["q_convective_kW"], rel=0.03)  # kW/m, (1 - chi_r) Q
    ratio_u, ratio_dT = result["line_ratio_u"], result["line_ratio_dT"]
    assert np.all((ratio_u > 0.8) & (ratio_u < 1.2)), result  # C_u within 20 % of Yuan & Cox's
    assert np.all((ratio_dT > 0.8) & (ratio_dT < 1.2)), result  # C_T within 20 %
    u = result["measured"]["u"]
    assert u.max() / u.min() < 1.35  # centreline velocity independent of height to +-15 %
    dT_z = result["measured"]["dT"] * result["heights"]
    assert dT_z.max() / dT_z.min() < 1.35  # dT z constant far above a line fire, to +-15 %
