"""Linear analysis of the sampled loop on the flexible axis: it must agree with the MuJoCo replay."""
import numpy as np
import pytest

from adrc_mj.mount.analysis import axis_model, loop_eigenvalues, spectral_radius
from adrc_mj.mount.plant import Mount
from adrc_mj.core.paper import paper_row
from adrc_mj.scenarios import SCENARIOS

EST = SCENARIOS["mount-estimated"]  # the hand-estimated axis these verdicts were checked against by replay


@pytest.fixture(scope="module")
def mount():
    return Mount(EST.mount)


def test_axis_model_has_the_75_rad_s_mode_when_sliding(mount):
    A, _ = axis_model(mount, "sliding")
    freqs = np.abs(np.linalg.eigvals(A).imag)
    assert freqs.max() == pytest.approx(75.0, abs=0.5)


@pytest.mark.parametrize("obs", ["eso3", "eso5", "reso", "am-eso3", "am-eso5"])
def test_table3_loops_are_stable(mount, obs):
    assert spectral_radius(obs, paper_row(3, obs)["omega_o"], scenario=EST, mount=mount) < 1.0


def test_am_reso_at_450_is_unstable_through_the_flexible_mode(mount):
    ev = loop_eigenvalues("am-reso", 450.0, scenario=EST, mount=mount)
    worst = ev[np.argmax(np.abs(ev))]
    assert abs(worst) > 1.0
    assert 55.0 < abs(np.angle(worst)) / 1e-3 < 75.0  # the structural mode, pulled down by the loop
    assert spectral_radius("am-reso", 450.0, scenario=EST, mount=mount, stiffness_scale=1000.0) < 1.0  # rigid
    assert spectral_radius("am-reso", 600.0, scenario=EST, mount=mount) < 1.0


def test_bad_regime_is_an_error(mount):
    with pytest.raises(ValueError, match="regime"):
        axis_model(mount, "rolling")


def test_tracking_regime_is_lugre_linearised_its_dc_gain_the_slope_of_the_friction_curve(mount):
    from adrc_mj.mount.analysis import lugre_small_signal
    v0, fr = 3.63e-4, EST.mount.friction_az.params()
    a0, b0, kz, cv = lugre_small_signal(fr, v0)
    slope = (fr.steady_state(v0 * (1 + 1e-6)) - fr.steady_state(v0 * (1 - 1e-6))) / (2e-6 * v0)
    assert kz * b0 / a0 + cv == pytest.approx(slope, rel=1e-6)
    assert slope < 0 and cv < -100  # velocity weakening at the tracking speed, left out by the sliding regime
    A, B = axis_model(mount, "tracking", v0=v0)
    assert (A[4, 2], A[4, 4]) == (b0, -a0) and B[4] == 0.0
    sliding, _ = axis_model(mount, "sliding")
    Minv = np.linalg.inv(_M(mount))  # the friction's damping acts on the motor: cv in place of s2
    assert np.allclose(A[2:4, 2], sliding[2:4, 2] - Minv[:, 0] * (cv - fr.s2), rtol=1e-12)
    assert np.max(np.linalg.eigvals(A).real) > 1.0  # open loop, velocity weakening destabilises the axis


def _M(mount):
    import mujoco
    m, d = mount.model, mount.data
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    dofs = [m.joint(j).dofadr[0] for j in ("az_motor", "az_flex")]
    return M[np.ix_(dofs, dofs)]


def test_the_elevations_linear_loop_is_held_by_the_bristles_and_loses_its_flexible_mode_in_sliding():
    # docs/sky.md: on the sky the elevation's ADR loop at Table 3's omega_o is stable only while the friction's
    # bristles damp it (pre-sliding); in sliding an oscillation above its 115 rad/s free mode grows
    import math

    from adrc_mj.mount.analysis import loop_eigenvalues, spectral_radius

    assert spectral_radius("eso3", 140.0, "sky", "sticking", axis="el") < 1.0
    ev = loop_eigenvalues("eso3", 140.0, "sky", "sliding", axis="el")
    worst = np.log(ev[np.argmax(np.abs(ev))]) / 1e-3
    assert worst.real > 0 and abs(worst.imag) > 115.0  # 229 rad/s, growing at 9.4 /s
    assert spectral_radius("am-reso", 60.0, "sky", "sliding", axis="el") < 1.0  # the one that follows the slew best
    assert spectral_radius("kfeso5", 32.21, "sky", "sticking", axis="el") > 1.0  # lost even in the zenith band
    with pytest.raises(ValueError, match="axis='tilt'"):
        spectral_radius("eso3", 140.0, "sky", "sliding", axis="tilt")
    assert math.isfinite(spectral_radius("eso3", 140.0))  # the azimuth as before
