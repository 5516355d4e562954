"""The MuJoCo telescope mount: model, modal properties, sensors, actuation, errors, closed loop."""

import copy
import math
import xml.etree.ElementTree as ET
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from adrc_mj.core.friction import LuGreParams
from adrc_mj.mount.params import (ELEVATION_FRICTION, ENCODER_QUANTUM, TAU_I_MAX, DisturbanceParams, ElevationHold,
                                  EncoderParams, Friction, MountParams, model_path)
from adrc_mj.mount.plant import Mount

QUIET = MountParams(friction_az=Friction(enabled=False), friction_el=Friction(enabled=False),
                    disturbance=DisturbanceParams(enabled=False))


@pytest.fixture(scope="module")
def home():
    m = mujoco.MjModel.from_xml_path(str(model_path()))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home"))
    mujoco.mj_forward(m, d)
    return m, d


def _dof(m, name):
    return int(m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)])


def _axis_inertias(m, d, motor, flex):
    """J1 (rotor), J2 (load) of one axis from the model's own mass matrix: M = [[J1+J2, J2], [J2, J2]]."""
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    i, j = _dof(m, motor), _dof(m, flex)
    assert M[i, j] == pytest.approx(M[j, j], rel=1e-12)  # the flex hinge is on the motor's axis
    return M[i, i] - M[j, j], M[j, j]


# ----------------------------------------------------------------------------- the model
def test_model_files_and_structure():
    scene = model_path()
    assert scene.name == "scene.xml" and scene.is_absolute() and scene.is_file()
    mount_xml = model_path("telescope_mount.xml")
    m = mujoco.MjModel.from_xml_path(str(scene))
    assert m.opt.timestep == 0.001 and m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    for j in ("az_motor", "az_flex", "el_motor", "el_flex"):
        assert m.jnt_type[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] == mujoco.mjtJoint.mjJNT_HINGE
    for cam in ("fixed", "track"):
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, cam) >= 0
    track = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "track")
    assert m.cam_mode[track] == mujoco.mjtCamLight.mjCAMLIGHT_TARGETBODY
    assert m.cam_targetbodyid[track] == mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "tube")
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home") >= 0
    root = ET.parse(mount_xml).getroot()
    comp = root.find("compiler")
    assert comp.get("angle") == "radian" and comp.get("autolimits") == "true"
    bodies = root.iter("body")
    for b in bodies:
        assert b.find("inertial") is not None, f"body {b.get('name')} has no explicit <inertial>"
    assert root.find("default") is not None
    # compliance as joint stiffness/damping on a second hinge, not springdamper
    assert all(j.get("springdamper") is None for j in root.iter("joint"))
    assert all(j.get("springdamper") is None for j in root.find("default").iter("joint"))
    i_azf = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "az_flex")
    assert m.jnt_stiffness[i_azf] == 2.7e4
    # orthogonal axes: azimuth vertical, elevation horizontal
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    az = d.xaxis[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "az_motor")]
    el = d.xaxis[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "el_motor")]
    np.testing.assert_allclose(az, [0, 0, 1], atol=1e-12)
    assert abs(el @ az) < 1e-12 and abs(el[2]) < 1e-12


def test_vertical_axis_inertia_from_mass_matrix(home):
    m, d = home
    J1, J2 = _axis_inertias(m, d, "az_motor", "az_flex")
    assert J1 + J2 == pytest.approx(30.0, abs=1.0)  # the paper's identified J_hat
    assert J1 == pytest.approx(24.0, abs=0.5) and J2 == pytest.approx(6.0, abs=0.5)
    k = m.jnt_stiffness[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "az_flex")]
    c = m.dof_damping[_dof(m, "az_flex")]
    assert math.sqrt(k * (J1 + J2) / (J1 * J2)) == pytest.approx(75.0, abs=0.5)
    assert c / (2 * math.sqrt(k * J1 * J2 / (J1 + J2))) == pytest.approx(0.03, abs=1e-3)


def test_horizontal_axis_inertia_and_gravity_imbalance(home):
    m, d = home
    J1, J2 = _axis_inertias(m, d, "el_motor", "el_flex")
    assert J1 + J2 == pytest.approx(8.0, abs=0.5)
    k = m.jnt_stiffness[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "el_flex")]
    assert math.sqrt(k * (J1 + J2) / (J1 * J2)) == pytest.approx(115.0, abs=1.0)
    # small gravity torque at zenith: a few mm of imbalance on a ~40 kg tube, ~1 N m
    g_el = d.qfrc_bias[_dof(m, "el_flex")]
    assert 0.3 < abs(g_el) < 3.0
    # the axes are decoupled at zenith (block-diagonal mass matrix)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    i = [_dof(m, "az_motor"), _dof(m, "az_flex")]
    j = [_dof(m, "el_motor"), _dof(m, "el_flex")]
    assert np.max(np.abs(M[np.ix_(i, j)])) < 1e-9


def test_modal_analysis_of_the_linearised_model(home):
    """Eigenvalues of mjd_transitionFD at home (tube at zenith, no friction, no control): the free-free
    two-mass modes of each axis; s = log(lambda) / h."""
    m, d = home
    m = copy.copy(m)
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST  # transitionFD takes no RK4; the modes are the model's
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    n = 2 * m.nv + m.na
    A = np.zeros((n, n))
    mujoco.mjd_transitionFD(m, d, 1e-7, True, A, None, None, None)
    s = np.log(np.linalg.eigvals(A).astype(complex)) / m.opt.timestep
    osc = s[s.imag > 1.0]
    wn = np.sort(np.abs(osc))
    zeta = -osc.real[np.argsort(np.abs(osc))] / wn
    assert len(wn) == 2
    assert wn[0] == pytest.approx(75.0, abs=2.0)   # vertical axis
    assert wn[1] == pytest.approx(115.0, abs=3.0)  # horizontal axis
    np.testing.assert_allclose(zeta, 0.03, atol=0.005)
    # the rest are the rigid-body (near-zero) modes
    assert np.all(np.abs(s[np.abs(s.imag) <= 1.0]) < 1e-2)


def test_free_decay_through_the_simulator():
    """Rotor free, tube twisted on the azimuth compliance, released: the Mount's own substepping
    (RK4, 1 ms) rings at the 75 rad/s mode with ~3 % damping."""
    mt = Mount(QUIET)
    mt.reset()
    d = mt.data
    ia = mt.model.jnt_qposadr[mujoco.mj_name2id(mt.model, mujoco.mjtObj.mjOBJ_JOINT, "az_flex")]
    d.qpos[ia] = 1e-4
    mujoco.mj_forward(mt.model, d)
    x = []
    for _ in range(400):
        mt.step(0.0)
        x.append(d.qpos[ia])
    x = np.array(x)
    t = (np.arange(len(x)) + 1) * mt.Ts
    crossings = t[:-1][np.sign(x[:-1]) != np.sign(x[1:])]
    wd = np.pi / np.mean(np.diff(crossings))
    assert wd == pytest.approx(75.0 * math.sqrt(1 - 0.03**2), abs=2.0)
    peaks = [np.max(np.abs(x[k:k + 84])) for k in (0, 252)]  # ~3 periods apart
    zeta = math.log(peaks[0] / peaks[1]) / (75.0 * 0.252)
    assert zeta == pytest.approx(0.03, abs=0.01)


def test_steps_without_mujoco_warnings():
    mt = Mount(MountParams(encoder=EncoderParams(noise_std=5e-8), tau_i=3e-4, torque_limit=50.0))
    y = yp = mt.reset(seed=1)
    for k in range(3000):
        u = 1e5 * (1e-4 * math.sin(2 * math.pi * 0.5 * k * 1e-3) - y) - 3e3 * (y - yp) / 1e-3
        yp, y = y, mt.step(u)
    assert mt.warnings() == {}
    assert all(int(w.number) == 0 for w in mt.data.warning)
    assert np.all(np.isfinite(mt.data.qpos)) and abs(mt.q_el) < 1e-3


# ----------------------------------------------------------------------------- parameters and errors
@pytest.mark.parametrize("params, word", [
    (dict(Ts=0.0), "Ts=0.0 is not allowed: .* >= 1e-05"), (dict(Ts=-1e-3), "Ts=-0.001"),
    (dict(Ts=float("nan")), "Ts=nan"),
    (dict(Ts=2.0), "Ts=2.0 .* <= 1"), (dict(substeps=0), "substeps=0 .* >= 1"), (dict(substeps=1.5), "substeps=1.5"),
    (dict(substeps=10**6), "substeps=1000000 .* <= 1000")])
def test_bad_control_period_or_physics_step(params, word):
    with pytest.raises(ValueError, match=word):
        Mount(MountParams(**params))


def test_the_physics_step_is_the_control_period_over_the_substeps():
    assert Mount(MountParams(Ts=5e-4, substeps=1)).h == 5e-4
    mt = Mount(MountParams(Ts=2e-3, substeps=8))
    assert mt.h == 2.5e-4 and mt.model.opt.timestep == 2.5e-4 and mt.n_substeps == 8
    assert Mount().n_substeps == 1


@pytest.mark.parametrize("edit, word", [
    ('diaginertia="12 12 24"', 'diaginertia="12 12 -24"'),
    ('mass="40"', 'mass="-40"'),
])
def test_negative_inertia_in_a_modified_model(tmp_path, edit, word):
    src = model_path("telescope_mount.xml").read_text()
    assert edit in src
    bad = tmp_path / "bad_mount.xml"
    bad.write_text(src.replace(edit, word))
    with pytest.raises(ValueError, match="inertia"):
        Mount(model_path=bad)


def test_model_without_the_flex_joint_is_rejected(tmp_path):
    src = model_path("telescope_mount.xml").read_text().replace('name="az_flex"', 'name="az_spring"')
    bad = tmp_path / "renamed.xml"
    bad.write_text(src)
    with pytest.raises(ValueError, match="az_flex"):
        Mount(model_path=bad)


def test_the_mount_file_alone_also_loads():
    mt = Mount(model_path=model_path("telescope_mount.xml"))
    mt.step(0.0)
    assert mt.warnings() == {}


@pytest.mark.parametrize("make, word", [
    (lambda: MountParams(tau_i=-1e-4), "tau_i"),
    # no current loop: a frozen motor
    (lambda: MountParams(tau_i=1e13), r"tau_i=10000000000000.0 is not allowed: .* <= 0.01"),
    (lambda: MountParams(torque_limit=0.0), "torque_limit"),
    (lambda: DisturbanceParams(amplitude=-0.2), "amplitude"),
    (lambda: DisturbanceParams(omega=float("inf")), "omega"),
    (lambda: EncoderParams(bits=0), "bits"),
    (lambda: EncoderParams(noise_std=-1.0), "noise_std"),
    (lambda: ElevationHold(kp=-1.0), "kp"),
    (lambda: MountParams(friction_az="lugre"), "friction_az"),
])
def test_bad_parameters(make, word):
    with pytest.raises(ValueError, match=word):
        make()


def test_non_finite_torque_command():
    mt = Mount(QUIET)
    with pytest.raises(ValueError, match="finite"):
        mt.step(float("nan"))


# ----------------------------------------------------------------------------- sensors
def _run_open_loop(params, n=600, seed=3):
    mt = Mount(params)
    mt.reset(seed=seed)
    ys, qs = [], []
    for k in range(n):
        ys.append(mt.step(40.0 * math.sin(2 * math.pi * 2 * k * 1e-3)))
        qs.append(mt.q)
    return np.array(ys), np.array(qs), mt


def test_encoder_quantisation():
    ys, qs, _ = _run_open_loop(QUIET)
    assert ENCODER_QUANTUM == 2 * math.pi / 2**32
    counts = ys / ENCODER_QUANTUM
    np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)
    err = np.abs(ys - qs)
    assert np.max(err) <= ENCODER_QUANTUM / 2 * (1 + 1e-6)
    assert np.ptp(qs) > 1e4 * ENCODER_QUANTUM  # it really moved
    # a coarse encoder, to see quantisation at all
    ys16, qs16, _ = _run_open_loop(replace(QUIET, encoder=EncoderParams(bits=16)))
    q16 = 2 * math.pi / 2**16
    assert np.max(np.abs(ys16 - qs16)) <= q16 / 2 * (1 + 1e-9)
    assert len(np.unique(ys16)) < len(np.unique(ys))


def test_encoder_noise_is_seeded_and_has_the_given_std():
    p = replace(QUIET, encoder=EncoderParams(noise_std=5e-8))
    y1, q1, _ = _run_open_loop(p, n=4000, seed=7)
    y2, _, _ = _run_open_loop(p, n=4000, seed=7)
    y3, _, _ = _run_open_loop(p, n=4000, seed=8)
    np.testing.assert_array_equal(y1, y2)
    assert not np.array_equal(y1, y3)
    assert np.std(y1 - q1) == pytest.approx(5e-8, rel=0.05)


def test_subdivisional_error():
    p = replace(QUIET, encoder=EncoderParams(subdiv_amplitude=1e-7, subdiv_period=1e-5))
    ys, qs, _ = _run_open_loop(p)
    err = ys - qs
    assert np.max(np.abs(err - 1e-7 * np.sin(2 * np.pi * qs / 1e-5))) <= ENCODER_QUANTUM
    assert np.max(np.abs(err)) > 0.9e-7


def test_one_sample_delay():
    y0, q0, _ = _run_open_loop(QUIET)
    y1, q1, _ = _run_open_loop(replace(QUIET, encoder=EncoderParams(delay=True)))
    np.testing.assert_array_equal(q0, q1)
    np.testing.assert_array_equal(y1[1:], y0[:-1])
    assert y1[0] == 0.0  # the reading at reset


def test_reset_is_repeatable_and_takes_q0():
    a, _, mt = _run_open_loop(MountParams(encoder=EncoderParams(noise_std=5e-8)), seed=5)
    b, _, _ = _run_open_loop(MountParams(encoder=EncoderParams(noise_std=5e-8)), seed=5)
    np.testing.assert_array_equal(a, b)
    y = mt.reset(q0=0.1)
    assert mt.t == 0.0 and mt.q == 0.1 and abs(y - 0.1) <= 10 * 5e-8 and mt.dq == 0.0


# ----------------------------------------------------------------------------- actuation
@pytest.mark.parametrize("tau_i", [3e-4, TAU_I_MAX])  # the estimated loop, and the slowest allowed
def test_current_lag_is_a_first_order_lag(tau_i):
    u = 10.0
    mt = Mount(replace(QUIET, tau_i=tau_i))
    mt.reset()
    Ts = mt.Ts
    for k in range(6):
        mt.step(u)
        # exact mean over period k of u (1 - exp(-t / tau_i))
        expect = u * (1 - tau_i / Ts * math.exp(-k * Ts / tau_i) * (1 - math.exp(-Ts / tau_i)))
        assert mt.tau_applied == pytest.approx(expect, rel=1e-12)
        assert mt.tau_sat == u
    # what MuJoCo applied in the last substep is the lag's mean over that substep
    h = mt.h
    t0 = 5 * Ts + (mt.n_substeps - 1) * h
    last = u * (1 - tau_i / h * math.exp(-t0 / tau_i) * (1 - math.exp(-h / tau_i)))
    assert mt.data.ctrl[0] == pytest.approx(last, rel=1e-12)
    # off: the command goes straight through
    mt = Mount(QUIET)
    mt.step(u)
    assert mt.tau_applied == u


def test_saturation_clips_and_reports_the_applied_torque():
    mt = Mount(replace(QUIET, torque_limit=50.0))
    assert mt.step(120.0) is not None
    assert mt.tau_cmd == 120.0 and mt.tau_sat == 50.0 and mt.tau_applied == 50.0
    mt.step(-80.0)
    assert mt.tau_sat == -50.0 and mt.tau_applied == -50.0
    mt.step(20.0)
    assert mt.tau_applied == 20.0
    mt = Mount(replace(QUIET, torque_limit=50.0, tau_i=3e-4))
    for _ in range(20):
        mt.step(1e3)
        assert abs(mt.tau_applied) <= 50.0
    assert mt.tau_applied == pytest.approx(50.0, rel=1e-9)
    # the rotor's momentum agrees with the applied torque (rigid body, friction off): J q' ~ tau t
    mt = Mount(replace(QUIET, torque_limit=5.0))
    for _ in range(200):
        mt.step(1e3)
    M = np.zeros((mt.model.nv, mt.model.nv))
    mujoco.mj_fullM(mt.model, mt.data, M)
    L = M[0, 0] * mt.data.qvel[0] + M[0, 1] * mt.data.qvel[1]
    assert L == pytest.approx(5.0 * mt.t, rel=1e-6)


def test_disturbance_torque():
    mt = Mount(MountParams(friction_az=Friction(enabled=False)))
    mt.reset()
    d = []
    for _ in range(1000):
        mt.step(0.0)
        d.append(mt.tau_disturbance)
    d = np.array(d)
    t0 = np.arange(1000) * mt.Ts
    at = [np.sin(46.9 * (t0 + c * mt.h)) for c in (0.0, 0.5, 1.0)]
    expect = 0.2 * (at[0] + 4 * at[1] + at[2]) / 6  # RK4's mean over its stages (one step a period)
    np.testing.assert_allclose(d, expect, atol=1e-12)
    off = Mount(QUIET)
    off.step(0.0)
    assert off.tau_disturbance == 0.0


def test_friction_torque_is_reported_and_opposes_motion():
    mt = Mount(MountParams(disturbance=DisturbanceParams(enabled=False)))
    mt.reset()
    for _ in range(500):
        mt.step(10.0)  # > Fs: slides
    assert mt.dq > 0
    expect = -LuGreParams().steady_state(mt.dq)
    assert mt.tau_friction == pytest.approx(expect, rel=0.02)
    assert ELEVATION_FRICTION.Fc == pytest.approx(1.1)


# ----------------------------------------------------------------------------- closed loop
def _pd_run(params, qd, w=150.0, T=4.0, seed=0):
    mt = Mount(params)
    y = yp = mt.reset(seed=seed)
    J = 30.0
    kp, kd = J * w * w, 2 * 0.7 * w * J
    Ts = mt.Ts
    err, el = [], []
    for k in range(int(T / Ts)):
        t = k * Ts
        u = kp * (qd(t) - y) + kd * ((qd(t) - qd(t - Ts)) - (y - yp)) / Ts
        yp, y = y, mt.step(u)
        err.append(mt.q - qd(t + Ts))
        el.append(mt.q_el)
    assert mt.warnings() == {}
    return np.array(err), np.array(el)


def test_pd_holds_the_mount_still_with_friction():
    err, el = _pd_run(MountParams(), lambda t: 0.0, T=2.0)
    assert np.max(np.abs(err)) < 1e-6  # disturbance 0.2 N m, stiction: sub-arcsecond
    assert np.max(np.abs(el)) < 2e-4   # the elevation hold keeps the tube up


def test_pd_tracks_the_slow_sine_with_friction_and_disturbance():
    A = 2.89e-4
    err, _ = _pd_run(MountParams(), lambda t: A * math.sin(0.4 * math.pi * t), T=4.0)
    tail = err[1000:]
    assert np.sqrt(np.mean(tail**2)) < 0.05 * A


# ----------------------------------------------------------------------------- identification physics
def _lag_reference(commands, Ts, delay, tau_i, n=20000):
    """Fine explicit integration of the delayed command through the current loop: the mean torque per period."""
    dt = Ts / n
    lag, out, prev = 0.0, [], 0.0
    for u in commands:
        acc = 0.0
        for j in range(n):
            v = prev if (j + 0.5) * dt < delay else u
            lag += (v - lag) * (1 - math.exp(-dt / tau_i)) if tau_i else (v - lag)
            acc += lag
        out.append(acc / n)
        prev = u
    return np.array(out)


@pytest.mark.parametrize("delay_share, tau_i", [(0.5, 0.0), (1.0, 0.0), (0.3, 3e-4), (0.8, 1e-4)])
def test_computation_delay_holds_the_last_command_then_the_current_loop_lags(delay_share, tau_i):
    commands = [10.0, -4.0, 7.0, 7.0, 0.0]
    mt = Mount(replace(QUIET, delay=delay_share * 1e-3, tau_i=tau_i))
    mt.reset()
    got = []
    for u in commands:
        mt.step(u)
        got.append(mt.tau_applied)
    assert np.allclose(got, _lag_reference(commands, mt.Ts, delay_share * mt.Ts, tau_i), rtol=0, atol=2e-3)
    if tau_i == 0.0:  # exact: the delay's share of the period still has the previous command
        expect = [(1 - delay_share) * u + delay_share * p for u, p in zip(commands, [0.0] + commands[:-1])]
        assert got == pytest.approx(expect, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("share", [0.0, 0.4, 1.0])
def test_load_side_disturbance_is_a_torque_on_the_fork(share):
    mt = Mount(replace(QUIET, disturbance=DisturbanceParams(amplitude=0.3, omega=46.9, phase=1.0,
                                                             load_share=share)))
    mt.reset()
    mt.step(0.0)
    m, d = mt.model, mt.data
    t_last = mt.n_substeps * mt.h  # RK4's last stage, at the step's end, left its torques in qfrc_applied
    tau = 0.3 * math.sin(46.9 * t_last + 1.0)
    expect = np.zeros(m.nv)  # a torque about z on the fork, through MuJoCo's own Jacobian, plus the motor's share
    mujoco.mj_applyFT(m, d, np.zeros(3), np.array([0.0, 0.0, share * tau]), d.xpos[m.body("fork").id],
                      m.body("fork").id, expect)
    expect[m.joint("az_motor").dofadr[0]] += (1 - share) * tau
    assert np.allclose(d.qfrc_applied, expect, rtol=1e-12, atol=1e-15)


def test_axis_parameters_set_the_two_mass_mode_and_inertias():
    from adrc_mj.mount.params import AxisParams
    from adrc_mj.mount.mjcf import model_for
    axis = AxisParams(J=32.0, load_share=0.35, mode=58.0, zeta=0.08)
    m = model_for(MountParams(axis=axis))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    dofs = [m.joint("az_motor").dofadr[0], m.joint("az_flex").dofadr[0]]
    M2 = M[np.ix_(dofs, dofs)]
    K = np.diag([0.0, m.jnt_stiffness[m.joint("az_flex").id]])
    C = np.diag([0.0, m.dof_damping[dofs[1]]])
    assert M2[0, 0] == pytest.approx(32.0) and M2[1, 1] == pytest.approx(0.35 * 32.0)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(M2, K), -np.linalg.solve(M2, C)]])
    lam = np.linalg.eigvals(A)
    osc = lam[np.abs(lam.imag) > 1e-6][0]
    assert abs(osc) == pytest.approx(58.0, rel=1e-9) and -osc.real / abs(osc) == pytest.approx(0.08, rel=1e-9)
    again = model_for(MountParams(axis=axis))  # a copy of the caller's own: writing it changes no other
    again.jnt_stiffness[:] = 1.0
    assert again is not m and m.jnt_stiffness[m.joint("az_flex").id] == K[1, 1]


def test_a_run_leaves_nothing_behind_for_the_next_one():
    """A, then B, then A in one process: A's numbers twice. B builds a Mount with an axis of its own (as the loop
    analysis does) and scribbles over the models it was handed; none of it reaches A."""
    from adrc_mj import simulate
    from adrc_mj.mount.analysis import loop_eigenvalues
    from adrc_mj.mount.params import AxisParams
    from adrc_mj.mount.mjcf import load_model, model_for

    def run_a():
        return simulate("mount-estimated", "eso3", 140.0, {"T": 5.5}).costs

    first = run_a()
    stiffness = load_model().jnt_stiffness.copy()
    loop_eigenvalues("eso3", 140.0, scenario="mount")
    Mount(MountParams(axis=AxisParams(J=50.0, load_share=0.4, mode=120.0)))
    load_model().body_inertia[:] = 5.0
    model_for(MountParams()).jnt_stiffness[:] = 1.0
    assert np.array_equal(load_model().jnt_stiffness, stiffness) and run_a() == first
