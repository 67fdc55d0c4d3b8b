"""The default campfires at production quality against fire-plume correlations (docs/validation.md).

The campfires burn the SPH flame (issue 16): the air must receive the convective (1 - chi_r) Q, and the
plume above it must follow the correlations. Each is measured once its plume is established: after the
scene's own pre-roll (3D 3 s, 2D 3.5 s), checked by the heat carried up through each height, which equals the
heat received only over a steady plume (measured from ignition, as these tests did until 2026-12-24, the 3D
window 2-3.5 s still held the plume's head below 2.5 m and then the heat its start-up stored: the ratios at 2 m
read 1.01 instead of the established 1.31). The issue's bands: 3D within 20 % of Heskestad from the mean flame
height to 2.5 m and 25 % of McCaffrey; 2D within 20 % of the line plume's constants, u and dT z independent of
height to 15 %. Where the plume meets them they are asserted; where it does not yet (the 3D plume is too cold
below 1.5 m) a strict xfail asserts the issue's band, so fixing the physics turns it into a failure to be
promoted. The 3D campfire's unresolved turbulence is the plume closure (air.turbulence: plume) and the flame's
mixing time C = 1.0, set on this 50 kW campfire's mean flame height as the cloud-in-cell flame grid of before
read it; the 150 kW fire below was not used to set anything. Measured 2026-12-25 (AMD EPYC 2-core VM): the
shipped 3D campfire at 1, 1.5, 2, 2.5 m dT/Heskestad 0.77, 0.83, 0.83, 0.82, u/Heskestad 0.91, 1.02, 1.06,
1.08, dT/McCaffrey 0.71, 0.82, 0.84, 0.85, u/McCaffrey 0.82, 0.93, 0.98, 0.99; heat carried 0.99-1.08 of that
received. Its mean (50 % intermittency) flame height, read from its particles (study.metrics.
particle_flame_presence, the flame's own and grid-independent), is 0.74 m against Heskestad's 0.61 (1.20), the
150 kW fire's 1.64 m against 1.23 (1.33): the flame is too tall, and grows with Q by 2.22 where Heskestad's
grows by 2.01 (docs/validation.md).
A change that moves a ratio out
of these bands changed the plume's physics: say why in docs/validation.md before widening them.
Cost on the 2-core machine: 2D ~45 s, each 3D fire ~60-150 s.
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


@pytest.fixture(scope="module")
def plume3d(tmp_path_factory):
    """The shipped 3D campfire after its 3 s pre-roll, averaged over 0.5-3.5 s of the shot."""
    return validate_plume("configs/campfire3d.yaml", tmp_path_factory.mktemp("plume3d"), quality="production",
                          seconds=3.5, average_from=0.5, heights=[1.0, 1.5, 2.0, 2.5])


def test_3d_plume_is_established_and_carries_the_heat_the_air_receives(plume3d):
    """Above the flame (L50 0.74 m) nothing burns, so a steady plume carries up through every plane exactly
    the heat the air received, (1 - chi_r) Q: within 10 % at 1.5-2.5 m, or the average is not of an
    established plume (or the solver loses or makes heat)."""
    assert plume3d["preroll_s"] == pytest.approx(3.0)
    assert plume3d["q_delivered_kW"] == pytest.approx(plume3d["q_convective_kW"], rel=0.03)  # (1 - chi_r) Q
    ratio = plume3d["heat_flux_ratio"][1:]
    assert np.all(np.abs(ratio - 1.0) <= 0.1), ratio


def test_3d_campfire_centreline_against_heskestad_and_mccaffrey_above_the_flame(plume3d):
    """Issue 16's bands where the established plume meets them: dT0 within 20 % of Heskestad at 1.5-2.5 m and u0
    at 1-2.5 m (above his mean flame height L = 0.61 m); both within 25 % of McCaffrey at 1.5-2.5 m (his plume
    regime starts at 0.96 m for 50 kW)."""
    bands = (("heskestad", "dT", 0.2, slice(1, 4)), ("heskestad", "u", 0.2, slice(0, 4)),
             ("mccaffrey", "dT", 0.25, slice(1, 4)), ("mccaffrey", "u", 0.25, slice(1, 4)))
    for name, quantity, band, heights in bands:
        ratio = plume3d[f"{name}_ratio_{quantity}"][heights]
        assert np.all(np.abs(ratio - 1.0) <= band), (name, quantity, ratio)


@pytest.fixture(scope="module")
def fire150(tmp_path_factory):
    """The 3D campfire with a 150 kW fire over the same 0.5 m pile (three times the heat C was set on)."""
    return validate_plume("configs/campfire3d.yaml", tmp_path_factory.mktemp("fire150"), quality="production",
                          seconds=3.5, average_from=0.5, heights=[1.5, 2.0, 2.5],
                          overrides=["flame.sources[0].heat_release_rate=150kW", "embers.model=none"])


def test_3d_flame_height_grows_with_the_heat_release_rate_as_heskestads(plume3d, fire150):
    """From 50 to 150 kW over the same pile the mean flame height, read from the particles, grows by Heskestad's
    factor L(150 kW) / L(50 kW) = 2.01 within 25 % (the band of tests/solvers/test_flame_physics.py's burners):
    measured 2.22 (0.74 and 1.64 m)."""
    grown = fire150["measured"]["flame_height_50"] / plume3d["measured"]["flame_height_50"]
    expected = fire150["heskestad"]["flame_height"] / plume3d["heskestad"]["flame_height"]
    assert expected == pytest.approx(2.01, abs=0.01)
    assert expected * 0.75 <= grown <= expected * 1.25, grown


@pytest.mark.xfail(strict=True, reason="issue 16 part 7: the mean flame heights read from the particles are 1.20 "
                                       "(50 kW) and 1.33 (150 kW) of Heskestad's; docs/validation.md")
def test_3d_mean_flame_heights_are_heskestads(plume3d, fire150):
    """Issue 16's band: the 50 % intermittency height of the flame within 20 % of Heskestad's
    L = 0.235 Q^(2/5) - 1.02 D, for the shipped fire and for the 150 kW one."""
    for result in (plume3d, fire150):
        ratio = result["measured"]["flame_height_50"] / result["heskestad"]["flame_height"]
        assert abs(ratio - 1.0) <= 0.2, ratio


@pytest.mark.xfail(strict=True, reason="issue 16 part 7: the established 3D plume is too cold at 1 m "
                                       "(dT0/Heskestad 0.77, McCaffrey 0.71; docs/validation.md)")
def test_3d_campfire_meets_heskestad_and_mccaffrey_up_to_2_5_m(plume3d):
    for name, band in (("heskestad", 0.2), ("mccaffrey", 0.25)):
        for quantity in ("dT", "u"):
            ratio = plume3d[f"{name}_ratio_{quantity}"]
            assert np.all(np.abs(ratio - 1.0) <= band), (name, quantity, ratio)


def test_a_fire_nothing_was_set_on_carries_its_heat_in_heskestads_far_field(fire150):
    """The 150 kW fire's plume carries the heat it received above the flame, and its centreline is within 20 % of
    Heskestad's far field: u0 at 1.5-2.5 m (0.97-1.07) and dT0 at 2.5 m (0.83; at 1.5 and 2 m 0.77 and 0.81).
    The 20 and 60 kW fires of docs/validation.md are measured there, not here: each costs another minute or two
    of the suite."""
    assert np.all(np.abs(fire150["heat_flux_ratio"] - 1.0) <= 0.1), fire150["heat_flux_ratio"]
    assert np.all(np.abs(fire150["heskestad_ratio_u"] - 1.0) <= 0.2), fire150["heskestad_ratio_u"]
    assert abs(fire150["heskestad_ratio_dT"][2] - 1.0) <= 0.2, fire150["heskestad_ratio_dT"]


def test_2d_campfire_is_a_line_plume(tmp_path):
    """The shipped 2D campfire after its 3.5 s pre-roll, averaged over the 6 s after it (the 2D plume sways: a
    long window). The heat carried through 1-2 m is the heat received within 5 % (measured 0.99-1.01); u0 and
    dT0 z are independent of height to 15 % (1.08 and 1.13 of their lowest); C_u and C_T within 20 % of Yuan &
    Cox's at 1 and 1.5 m (1.02, 1.10 and 0.97, 1.07). At 2 m (u 1.11, C_T 1.10, 2026-12-25, C = 1.0; 1.16 and
    1.18 with C = 1.5) they are not asserted, as a bake on another CPU may round the sway differently;
    docs/validation.md keeps them."""
    result = validate_plume("configs/campfire2d.yaml", tmp_path, quality="production", seconds=6.0,
                            average_from=0.0, heights=[1.0, 1.5, 2.0])
    assert result["preroll_s"] == pytest.approx(3.5)
    assert result["q_delivered_kW"] == pytest.approx(result["q_convective_kW"], rel=0.03)  # kW/m, (1 - chi_r) Q
    assert np.all(np.abs(result["heat_flux_ratio"] - 1.0) <= 0.05), result["heat_flux_ratio"]
    ratio_u, ratio_dT = result["line_ratio_u"][:2], result["line_ratio_dT"][:2]
    assert np.all((ratio_u > 0.8) & (ratio_u < 1.2)), result  # C_u within 20 % of Yuan & Cox's
    assert np.all((ratio_dT > 0.8) & (ratio_dT < 1.2)), result  # C_T within 20 %
    u = result["measured"]["u"]
    assert u.max() / u.min() < 1.35  # centreline velocity independent of height to +-15 %
    dT_z = result["measured"]["dT"] * result["heights"]
    assert dT_z.max() / dT_z.min() < 1.35  # dT z constant far above a line fire, to +-15 %
