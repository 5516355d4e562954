"""LuGre friction: steady state, pre-sliding stiffness, exact bristle update, and MuJoCo's dcmotor LuGre."""
import dataclasses
import math

import numpy as np
import pytest

from adrc_mj.core.friction import LuGre, LuGreParams, steady_state, stribeck

P = LuGreParams()
H = 1e-3  # the mount's physics step


def test_defaults_are_the_issue_estimates():
    assert (P.Fc, P.Fs, P.vs, P.s0, P.s1, P.s2) == (2.2, 2.8, 1e-3, 1.7e5, 2.3e3, 5.0)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        (dict(Fc=-1.0), "Fc"),
        (dict(Fs=1.0), "Fs=1.0 is not allowed: it must be a finite number >= 2.2"),
        (dict(vs=0.0), "vs"),
        (dict(s0=float("nan")), "s0"),
        (dict(s1=float("inf")), "s1"),
        (dict(s2=-5.0), "s2"),
        (dict(Fc=0.0), "Fc"),
        (dict(s0="stiff"), "s0"),
    ],
)
def test_bad_params_raise_naming_the_value(kwargs, word):
    with pytest.raises(ValueError, match=word):
        LuGreParams(**kwargs)


def test_params_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        P.Fc = 1.0


def test_steady_state_curve_formula():
    v = np.array([-1.0, -1e-3, -1e-5, 0.0, 1e-5, 1e-3, 1.0])
    expect = (P.Fc + (P.Fs - P.Fc) * np.exp(-(v / P.vs) ** 2)) * np.sign(v) + P.s2 * v
    np.testing.assert_allclose(steady_state(P, v), expect, rtol=0, atol=1e-15)
    np.testing.assert_allclose(P.steady_state(v), expect, rtol=0, atol=1e-15)
    assert P.steady_state(1e-3) == pytest.approx(float(expect[5]), rel=1e-15)
    assert P.steady_state(0.0) == 0.0
    assert stribeck(P, 0.0) == P.Fs and stribeck(P, 1.0) == pytest.approx(P.Fc)


@pytest.mark.parametrize("v", [-0.5, -2e-3, -1e-4, 3e-5, 1e-3, 0.03, 1.0])
def test_constant_velocity_converges_to_stribeck_plus_viscous(v):
    f = LuGre(P)
    g = P.g(v)
    a = P.s0 * abs(v) / g
    n = int(math.ceil(40.0 / (a * H))) + 5  # 40 bristle time constants
    for _ in range(n):
        F = f.step(v, H)
    assert F == pytest.approx(P.steady_state(v), rel=1e-9)
    assert f.z == pytest.approx(g * math.copysign(1.0, v) / P.s0, rel=1e-9)
    assert abs(f.zdot) <= 1e-9 * abs(v)


def test_zero_velocity_holds_the_bristles():
    f = LuGre(P)
    f.step(1e-3, H)
    z = f.z
    for _ in range(100):
        F = f.step(0.0, H)
    assert f.z == z and F == P.s0 * z and f.zdot == 0.0


def _rotor_under_torque(tau, J=24.0, h=2e-5, T=0.6, ramp=0.0):
    """Rotor J x'' = tau(t) - F(x'), semi-implicit Euler with the exact bristle update; tau ramps to its
    final value over ``ramp`` seconds, then holds."""
    f = LuGre(P)
    x = v = 0.0
    F = 0.0
    for k in range(int(T / h)):
        u = tau * min(1.0, k * h / ramp) if ramp > 0.0 else tau
        v += h * (u - F) / J
        x += h * v
        F = f.step(v, h)
    return x, v, f


@pytest.mark.parametrize("tau", [0.05, 0.2, 0.5, 1.0])
def test_presliding_is_a_spring_of_stiffness_s0(tau):
    """A torque below Fc, applied slowly, moves the rotor by about tau / s0 and then it sticks.

    For monotone pre-sliding motion LuGre gives dz/dx = 1 - s0 z / g, so the exact curve is
    x = -(g / s0) ln(1 - tau / g) = (tau / s0) (1 + tau / (2 g) + ...), g ~ Fs at these speeds: a linear
    spring of stiffness s0 for tau << Fs, softening as tau approaches the breakaway torque."""
    x, v, f = _rotor_under_torque(tau, T=0.9, ramp=0.5)
    assert abs(v) < 1e-4 * P.vs  # stuck: no sliding
    assert f.z == pytest.approx(tau / P.s0, rel=1e-3)  # holding torque = s0 z
    assert x == pytest.approx(-(P.Fs / P.s0) * math.log(1.0 - tau / P.Fs), rel=0.01)
    if tau <= 0.2:  # the linear spring x = tau / s0, to within tau / (2 Fs) + 1 %
        assert x == pytest.approx(tau / P.s0, rel=tau / (2 * P.Fs) + 0.01)


def test_above_breakaway_it_slides():
    x, v, _ = _rotor_under_torque(3.5)  # > Fs
    assert v > 1e-3 and x > 100 * 3.5 / P.s0


def _rk4_reference(vs, h, sub=400):
    """Fine-step RK4 of z' = v - s0 |v| z / g(v) with each v held over its step; F at the step ends."""
    f = LuGre(P)
    z = 0.0
    dt = h / sub
    zs, Fs = [], []
    for v in vs:
        for _ in range(sub):
            k1 = f.rhs(z, v)
            k2 = f.rhs(z + 0.5 * dt * k1, v)
            k3 = f.rhs(z + 0.5 * dt * k2, v)
            k4 = f.rhs(z + dt * k3, v)
            z += dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        zs.append(z)
        Fs.append(P.s0 * z + P.s1 * f.rhs(z, v) + P.s2 * v)
    return np.array(zs), np.array(Fs)


def _profile(n, h):
    t = (np.arange(n) + 0.5) * h
    # reversals at mrad/s (Stribeck region) and a fast excursion (a h up to ~4: explicit Euler unstable)
    return 0.02 * np.sin(2 * np.pi * 4 * t) + 0.08 * np.sin(2 * np.pi * 1.5 * t) ** 9


def test_exact_update_matches_fine_step_reference():
    vs = _profile(600, H)
    zr, Fr = _rk4_reference(vs.tolist(), H)
    f = LuGre(P)
    z, F = [], []
    for v in vs.tolist():
        F.append(f.step(v, H))
        z.append(f.z)
    np.testing.assert_allclose(z, zr, rtol=0, atol=1e-9 * P.Fs / P.s0)
    np.testing.assert_allclose(F, Fr, rtol=0, atol=1e-8 * P.Fs)


def test_exact_update_matches_continuous_model():
    """Smooth v(t), reference by an adaptive stiff solver (Radau): the exact update, with v sampled at the
    step midpoints, tracks the continuous bristle state to 1 % of Fs / s0.  (The s1 z' term inherits the
    velocity's sampling: in pre-sliding z' ~ v, so s1 times the half-step velocity change, not the bristle
    update, sets the difference in F; hence z, and s0 z, are compared.)"""
    from scipy.integrate import solve_ivp

    n = 600
    w = 2 * np.pi * 4

    def vfun(t):
        return 0.02 * np.sin(w * t) + 0.05 * np.sin(2 * np.pi * 1.5 * t) ** 9

    fr = LuGre(P)
    tv = (np.arange(n) + 1) * H
    sol = solve_ivp(lambda t, z: [fr.rhs(z[0], vfun(t))], (0.0, n * H), [0.0], method="Radau",
                    rtol=1e-10, atol=1e-16, t_eval=tv, max_step=H / 4)
    zc = sol.y[0]
    f = LuGre(P)
    z = []
    for k in range(n):
        f.step(float(vfun((k + 0.5) * H)), H)
        z.append(f.z)
    assert np.max(np.abs(np.array(z) - zc)) < 0.01 * P.Fs / P.s0


def test_explicit_euler_at_the_physics_step_is_unstable_where_exact_is_fine():
    v = 0.1  # a h = s0 |v| h / g = 3.9 > 2
    ex, eu = LuGre(P), LuGre(P)
    for _ in range(60):
        Fx = ex.step(v, H)
        Fe = eu.step_euler(v, H)
    assert Fx == pytest.approx(P.steady_state(v), rel=1e-9)
    assert not (abs(Fe) < 1e3 * P.Fs)  # diverged (or overflowed to inf/nan)
    # at a h ~ 1.5 Euler is stable but its transient oscillates: bristle overshoot ~50 % of z_ss
    v = 0.04
    ex, eu = LuGre(P), LuGre(P)
    zx, ze = [], []
    for _ in range(20):
        ex.step(v, H), eu.step_euler(v, H)
        zx.append(ex.z), ze.append(eu.z)
    zss = P.g(v) / P.s0
    assert max(zx) <= zss * (1 + 1e-12)
    assert max(ze) > 1.3 * zss


@pytest.mark.parametrize("k", [0.8, 1.2])
def test_scaled_model_scales_the_torque_exactly(k):
    a, b = LuGre(P), LuGre(P.scaled(k))
    vs = _profile(400, H).tolist()
    for v in vs:
        Fa, Fb = a.step(v, H), b.step(v, H)
        assert Fb == pytest.approx(k * Fa, rel=1e-9, abs=1e-12)
    assert P.scaled(k).vs == P.vs
    with pytest.raises(ValueError, match="factor"):
        P.scaled(0.0)


@pytest.mark.parametrize("h, amp", [(2e-5, 0.01), (H, 0.1)])
def test_agrees_with_mujoco_dcmotor_lugre(h, amp):
    """Independent cross-check: MuJoCo's dcmotor actuator with its built-in LuGre option
    (``lugre="s0 s1 Fc Fs vs"``, sigma_2 through the actuator ``damping``), passive (``input="none"``,
    ``motorconst="0 0"``: no electrical branch), driven through the same velocity profile (qvel imposed
    before each mj_step).  At the mount's 1 ms step with speeds where explicit Euler diverges, MuJoCo 4's
    bristle update agrees with ours to round-off; the contract tested is "within 1 % of Fs"."""
    mujoco = pytest.importorskip("mujoco")
    xml = f"""
    <mujoco>
      <option timestep="{h}" integrator="implicitfast" gravity="0 0 0"/>
      <worldbody>
        <body>
          <joint name="j" type="hinge" axis="0 0 1"/>
          <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
        </body>
      </worldbody>
      <actuator>
        <dcmotor name="fr" joint="j" input="none" motorconst="0 0" resistance="1"
                 lugre="{P.s0} {P.s1} {P.Fc} {P.Fs} {P.vs}" damping="{P.s2}"/>
      </actuator>
    </mujoco>"""
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:  # pragma: no cover - MuJoCo < 3.7
        pytest.skip(f"this MuJoCo has no dcmotor LuGre: {exc}")
    data = mujoco.MjData(model)
    assert model.na == 1  # the bristle deflection is the activation
    n = int(0.6 / h)
    t = np.arange(n) * h
    vs = amp * (np.sin(2 * np.pi * t / 0.3) + 0.4 * np.sin(2 * np.pi * t / 0.05))
    f = LuGre(P)
    F_ours, F_mj = np.empty(n), np.empty(n)
    for k in range(n):
        v = float(vs[k])
        # ours: force at the start of the step, from the state before the update (as MuJoCo reports it)
        r = v / P.vs
        g = P.Fc + (P.Fs - P.Fc) * math.exp(-r * r)
        F_ours[k] = P.s0 * f.z + P.s1 * (v - P.s0 * abs(v) * f.z / g) + P.s2 * v
        f.step(v, h)
        data.qvel[0] = v
        mujoco.mj_step(model, data)
        F_mj[k] = -(data.actuator_force[0] + data.qfrc_damper[0])  # friction opposing the motion
    err = np.max(np.abs(F_ours - F_mj))
    assert err < 0.01 * P.Fs, f"max |F_ours - F_dcmotor| = {err:.3g} N m"
    # and the bristle states agree
    assert data.act[0] == pytest.approx(f.z, rel=0.01, abs=0.01 * P.Fs / P.s0)


# ----------------------------------------------------------------------------- against MuJoCo's own LuGre
def _native_scene(tmp_path, p: LuGreParams):
    """The scene with MuJoCo's native LuGre (a passive dcmotor, ``input="none"``) on the azimuth motor."""
    from adrc_mj.mount.params import model_path

    mount = model_path("telescope_mount.xml").read_text().replace("</actuator>", f"""  <dcmotor name="az_lugre"
        joint="az_motor" input="none" motorconst="0 0" resistance="1" damping="{p.s2}"
        lugre="{p.s0} {p.s1} {p.Fc} {p.Fs} {p.vs}"/>
  </actuator>""")
    (tmp_path / "telescope_mount.xml").write_text(mount)
    (tmp_path / "scene.xml").write_text(model_path("scene.xml").read_text())
    return tmp_path / "scene.xml"


@pytest.mark.parametrize("regime, amplitude, omega, periods", [
    ("presliding", 1.0, 2 * math.pi, 2000),  # below Fc: the rotor stays on its bristles, ~7 urad
    ("stick-slip", 3.2, 2 * math.pi, 2000),  # above Fs: it breaks away and sticks again each half period
    ("reversals", 2.6, 0.4 * math.pi, 5000),  # the reference's slow reversals
])
def test_the_plants_lugre_path_agrees_with_mujocos_native_dcmotor_lugre(tmp_path, regime, amplitude, omega, periods):
    """The same LuGre equations two ways: the engine's (qfrc_applied, the bristle outside MuJoCo, the force at each
    step's midpoint) and MuJoCo's passive dcmotor (the bristle an activation state). Under one torque history the
    engine's azimuth at the default step is within 3e-4 (of its peak) of MuJoCo's at a 16x finer step (measured:
    1.0e-4, 4.5e-5, 1.9e-5; with the friction at each step's start instead, 1.6e-3, 2.9e-3, 2.8e-4), and MuJoCo's
    own path converges to it: a fault in either parts them."""
    from adrc_mj.mount.params import DisturbanceParams, Friction, MountParams
    from adrc_mj.mount.plant import Mount

    p = LuGreParams()
    native = _native_scene(tmp_path, p)
    quiet = dict(disturbance=DisturbanceParams(enabled=False), friction_el=Friction(enabled=False))

    def azimuth(substeps, path, friction):
        mt = Mount(MountParams(substeps=substeps, friction_az=friction, **quiet), model_path=path)
        mt.reset()
        q = np.empty(periods)
        for k in range(periods):
            mt.step(amplitude * math.sin(omega * k * 1e-3))
            q[k] = mt.q
        return q

    fine = azimuth(32, native, Friction(enabled=False))
    scale = np.abs(fine).max()
    ours = azimuth(MountParams().substeps, None, Friction(lugre=p))
    theirs = [azimuth(n, native, Friction(enabled=False)) for n in (2, 8)]
    assert np.abs(ours - fine).max() / scale < 3e-4
    assert np.abs(theirs[1] - fine).max() < np.abs(theirs[0] - fine).max() / 3  # MuJoCo's converges (first order)
