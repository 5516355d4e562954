"""The mount's MuJoCo model: the MJCF (``models/scene.xml``) compiled, checked, and written with a scenario's axis.

The MJCF is compiled once per file and cached privately; :func:`load_model` and :func:`model_for` hand out copies,
which the caller owns, so that nothing one run writes into its model reaches another.
"""
from __future__ import annotations

import copy
import functools
import math
from pathlib import Path

import mujoco
import numpy as np

from adrc_mj.mount.params import AxisParams, MountParams, check_that, model_path

__all__ = ["load_model", "model_for", "apply_params", "apply_axis", "validate_model"]

#: the largest MJCF file read (the committed scene is 8 kB): /dev/zero or a huge file is refused unread
MAX_MJCF_BYTES = 2**24

_JOINTS = ("az_motor", "az_flex", "el_motor", "el_flex")



def load_model(path: str | Path | None = None) -> mujoco.MjModel:
    """A mount model compiled from an MJCF file (default :func:`model_path` ``("scene.xml")``) and checked: a
    copy that the caller owns (the compiled model is cached per file: compiling takes about 20 ms)."""
    return copy.copy(_compiled(path))


def _compiled(path: str | Path | None = None, visual: bool = True) -> mujoco.MjModel:
    """The cached compiled model of ``path``, shared: never handed out, never written; ``visual`` False: without
    its geoms, cameras and lights (:func:`model_for`)."""
    path = Path(path).resolve() if path is not None else model_path()
    return _compile(path, path.stat().st_mtime_ns if path.is_file() else 0, visual)


@functools.lru_cache(maxsize=16)
def _compile(path: Path, mtime_ns: int, visual: bool = True) -> mujoco.MjModel:
    if path.exists() and not path.is_file():  # a folder, a FIFO (MuJoCo would wait on it for ever), a device
        raise ValueError(f"mount model {str(path)!r} is not a regular file")
    if path.is_file() and path.stat().st_size > MAX_MJCF_BYTES:
        raise ValueError(f"mount model {str(path)!r} is {path.stat().st_size:,} bytes: no MJCF of a mount is "
                         f"larger than {MAX_MJCF_BYTES:,}")
    try:
        if visual:
            model = mujoco.MjModel.from_xml_path(str(path))
        else:  # what only a renderer reads: every forward pass would place them (about a tenth of a step)
            spec = mujoco.MjSpec.from_file(str(path))
            for element in [*spec.geoms, *spec.cameras, *spec.lights]:
                spec.delete(element)
            model = spec.compile()
    except ValueError as exc:  # MuJoCo's compiler errors (e.g. negative inertia) are ValueErrors
        raise ValueError(f"invalid mount model {path}: {exc}") from exc
    validate_model(model, path)
    return model


def model_for(params: MountParams, path: str | Path | None = None, visual: bool = True) -> mujoco.MjModel:
    """A model for a simulation with ``params``, owned by the caller: the MJCF with ``params`` written in.
    ``visual`` False leaves out the geoms, cameras and lights, which only a renderer reads (the inertias are the
    bodies' own ``<inertial>``; the contacts are off): the same dynamics bit for bit, for a simulation nobody
    watches."""
    base = _compiled(path, visual)
    model = copy.copy(base)
    apply_params(model, params, base)
    return model


def apply_params(model: mujoco.MjModel, params: MountParams, base: mujoco.MjModel) -> None:
    """Write what ``params`` sets of the model into ``model`` (a copy of ``base``): the axis and the timestep."""
    apply_axis(model, params.axis, base)
    model.opt.timestep = params.Ts / params.substeps


def apply_axis(model: mujoco.MjModel, axis: AxisParams, base: mujoco.MjModel) -> None:
    """Write ``axis`` into ``model`` (a copy of ``base``): the rotor's and the fork's vertical inertias and the
    compliance's stiffness and damping. Inertias are measured on ``base`` with ``mj_fullM`` (tube at zenith)."""
    d = mujoco.MjData(base)
    mujoco.mj_resetDataKeyframe(base, d, 0) if base.nkey else mujoco.mj_resetData(base, d)
    mujoco.mj_forward(base, d)
    M = np.zeros((base.nv, base.nv))
    mujoco.mj_fullM(base, d, M)
    jnt = {j: mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_JOINT, j) for j in ("az_motor", "az_flex")}
    i_m, i_f = int(base.jnt_dofadr[jnt["az_motor"]]), int(base.jnt_dofadr[jnt["az_flex"]])
    J_load_now, J_all_now = M[i_f, i_f], M[i_m, i_m]
    J_load = axis.load_share * axis.J
    J_rotor = axis.J - J_load
    rotor = mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_BODY, "az_rotor")
    fork = mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_BODY, "fork")
    model.body_inertia[rotor, 2] = base.body_inertia[rotor, 2] + J_rotor - (J_all_now - J_load_now)
    izz = base.body_inertia[fork, 2] + J_load - J_load_now
    check_that(izz > 0.0, f"axis.load_share={axis.load_share!r} at J={axis.J!r} leaves the fork no inertia of its own")
    model.body_inertia[fork, 2] = izz
    model.body_inertia[fork, :2] = np.maximum(base.body_inertia[fork, :2], 0.5 * izz)  # a physical body
    k = axis.mode**2 * J_rotor * J_load / axis.J
    model.jnt_stiffness[jnt["az_flex"]] = k
    model.dof_damping[i_f] = 2.0 * axis.zeta * math.sqrt(k * J_rotor * J_load / axis.J)


def validate_model(m: mujoco.MjModel, name="<given MjModel>") -> None:
    """The joints, actuators and physical values the engine relies on; ValueError naming what is wrong."""
    for j in _JOINTS:
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
        check_that(i >= 0, f"mount model {name} has no joint named {j!r}")
        check_that(m.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE, f"joint {j!r} must be a hinge")
    for j in ("az_flex", "el_flex"):
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
        check_that(m.jnt_stiffness[i] > 0.0, f"joint {j!r} needs a positive stiffness, got {m.jnt_stiffness[i]}")
        check_that(m.dof_damping[m.jnt_dofadr[i]] >= 0.0, f"joint {j!r} needs a non-negative damping")
    for b in range(1, m.nbody):
        body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
        check_that(m.body_mass[b] > 0.0, f"body {body!r}: mass must be positive, got {m.body_mass[b]}")
        check_that(bool(np.all(m.body_inertia[b] > 0.0)),
               f"body {body!r}: principal inertias must be positive, got {m.body_inertia[b].tolist()}")
    check_that(m.opt.timestep > 0.0, f"model timestep must be positive, got {m.opt.timestep}")
    scalar = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    check_that(m.nq == m.nv and all(int(t) in scalar for t in m.jnt_type),
               f"mount model {name}: every joint must be a hinge or a slide (the engine's RK4 integrates qpos as "
               f"qvel), got joint types {[int(t) for t in m.jnt_type]}")
    for actuator in ("az", "el"):
        check_that(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, actuator) >= 0,
               f"mount model {name} has no actuator named {actuator!r}")
