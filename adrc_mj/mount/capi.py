"""MuJoCo's C API from compiled code: ``mj_forward`` and the checks ``mj_step`` makes called straight from numba,
raw pointers into ``MjData``, and MuJoCo's warnings kept off stdout.

The engine (:mod:`adrc_mj.mount.engine`) holds each simulation's ``MjModel``, ``MjData`` and array addresses in a
row of integers and rebuilds typed pointers from them inside its compiled loop: :func:`f64`, :func:`i32` and
:func:`void` are the casts, :data:`mj_forward` and the checks symbols of the wheel's ``libmujoco``.

MuJoCo's warnings are errors in the engine: it reads the warning counters (:func:`warnings_raised`) after every
period. MuJoCo's own warning printer (stdout and ``MUJOCO_LOG.TXT`` in the working directory) is replaced on
import by a compiled no-op; the engine reports every warning through Python's :mod:`warnings` instead.
"""
from __future__ import annotations

import ctypes
from pathlib import Path

import mujoco
import numba
from llvmlite import binding as _llvm
from numba import types
from numba.extending import intrinsic

from adrc_mj.core.jit import jit

LIB_PATH = next(str(p) for p in Path(mujoco.__file__).parent.glob("libmujoco.so*"))
_llvm.load_library_permanently(LIB_PATH)
mj_forward = types.ExternalFunction("mj_forward", types.void(types.voidptr, types.voidptr))
mj_checkPos = types.ExternalFunction("mj_checkPos", types.void(types.voidptr, types.voidptr))
mj_checkVel = types.ExternalFunction("mj_checkVel", types.void(types.voidptr, types.voidptr))
mj_checkAcc = types.ExternalFunction("mj_checkAcc", types.void(types.voidptr, types.voidptr))
NWARN = int(mujoco.mjtWarning.mjNWARNING)


@numba.cfunc(types.void(types.voidptr))
def _quiet_warning(msg):  # MuJoCo would print and append to ./MUJOCO_LOG.TXT; the engine reads the counters
    return


ctypes.c_void_p.in_dll(ctypes.CDLL(LIB_PATH), "mju_user_warning").value = _quiet_warning.address


@intrinsic
def f64(typingctx, addr):
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(types.CPointer(types.float64)))
    return types.CPointer(types.float64)(types.uintp), codegen


@intrinsic
def i32(typingctx, addr):
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(types.CPointer(types.int32)))
    return types.CPointer(types.int32)(types.uintp), codegen


@intrinsic
def void(typingctx, addr):
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(types.voidptr))
    return types.voidptr(types.uintp), codegen


#: the columns of a simulation's row of addresses (``A``): model, data, qpos, qvel, qfrc_applied, ctrl, warnings,
#: qacc, act, act_dot (an actuator's own state, e.g. MuJoCo's native LuGre bristle, which the RK4 step integrates)
A_MODEL, A_DATA, A_QPOS, A_QVEL, A_QFRC, A_CTRL, A_WARN, A_QACC, A_ACT, A_ACT_DOT, NA = range(11)


def addresses(model: mujoco.MjModel, data: mujoco.MjData) -> list[int]:
    """One simulation's row of :data:`A_MODEL` ... :data:`A_WARN`."""
    return [model._address, data._address, data.qpos.ctypes.data, data.qvel.ctypes.data,
            data.qfrc_applied.ctypes.data, data.ctrl.ctypes.data, data.warning.lastinfo.ctypes.data,
            data.qacc.ctypes.data, data.act.ctypes.data, data.act_dot.ctypes.data]


@jit
def warnings_raised(A, i):
    """How many warnings MuJoCo has raised in simulation ``i`` (the counters of ``data.warning``)."""
    w = numba.carray(i32(A[i, A_WARN]), (2 * NWARN,))
    total = 0
    for j in range(NWARN):
        total += w[2 * j + 1]
    return total
