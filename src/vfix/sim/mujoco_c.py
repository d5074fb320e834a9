"""MuJoCo's C functions called from compiled kernels, without Python in between.

The judge measures a few pairs per cycle, and through the Python binding each
measurement costs its ~1 µs of C plus ~3 µs of Python around it (the call, the scalar
bookkeeping in numpy); the servo step's inertia feed-forward likewise. :func:`geom_distance`
and :func:`mul_m` call the same C functions (``mj_geomDistance``, ``mj_mulM``) of the same
``libmujoco`` the binding wraps, from inside a numba kernel, on the model and data the
binding owns (``MjModel._address``, ``MjData._address``): the numbers are the binding's,
to the bit.

A function's address is an argument, not a constant compiled in, so the kernels that
use it stay in numba's on-disk cache across processes (a library loads at another
address in each).

One difference from the binding: MuJoCo's errors are turned into Python exceptions only
inside the binding's calls; a ``mju_error`` raised here would end the process. The errors
``mj_geomDistance`` raises are for pairs it has no distance function for, and a bad geom id
reads outside the model's arrays, so every caller checks the ids and measures each pair
once through the binding first (:func:`check_pairs`). ``mj_mulM`` raises none; its
caller checks the vectors' sizes.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import mujoco
from llvmlite import ir
from numba import types
from numba.core.extending import intrinsic

from vfix.errors import SimulationError

#: Library file names of MuJoCo's wheels (Linux, macOS, Windows), in its package folder.
_LIBRARY_PATTERNS = ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll")


def _library() -> ctypes.CDLL:
    folder = Path(mujoco.__file__).parent
    for pattern in _LIBRARY_PATTERNS:
        for path in sorted(folder.glob(pattern)):
            return ctypes.CDLL(str(path))  # the binding's own copy: already loaded
    raise SimulationError(
        f"no MuJoCo library ({', '.join(_LIBRARY_PATTERNS)}) in {folder}: reinstall the "
        f"mujoco package from its wheel (pip install --force-reinstall mujoco)"
    )


_LIBRARY = _library()
#: Addresses of the C functions ``mj_geomDistance`` and ``mj_mulM``.
GEOM_DISTANCE = ctypes.cast(_LIBRARY.mj_geomDistance, ctypes.c_void_p).value
MUL_M = ctypes.cast(_LIBRARY.mj_mulM, ctypes.c_void_p).value


def addresses(function: int, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[int, int, int]:
    """``(function, model, data)`` addresses for a kernel; valid while ``model`` and
    ``data`` live (the caller keeps them).
    """
    return function, model._address, data._address


def check_pairs(
    model: mujoco.MjModel, data: mujoco.MjData, geoms_a, geoms_b, distmax_m: float
) -> None:
    """Check the geom ids and measure every pair once through the binding, so that an
    error is an exception here (the binding does not check the ids itself).

    Raises:
        SimulationError: An id that is no geom of ``model``, or a pair MuJoCo cannot
            measure (its message says which and why).
    """
    bad = [int(g) for g in (*geoms_a, *geoms_b) if not 0 <= int(g) < model.ngeom]
    if bad:
        raise SimulationError(f"geom ids {bad} are not in the model (it has {model.ngeom})")
    for a in geoms_a:
        for b in geoms_b:
            try:
                mujoco.mj_geomDistance(model, data, int(a), int(b), distmax_m, None)
            except Exception as e:  # mujoco.FatalError, or a bad id's ValueError
                raise SimulationError(
                    f"MuJoCo cannot measure the distance of geoms {a} and {b}: {e}"
                ) from e


def _pointer(context, builder, array_type, array):
    return context.make_array(array_type)(context, builder, array).data


@intrinsic
def mul_m(typingctx, function, model, data, res, vec):
    """``mj_mulM(model, data, res, vec)`` in a kernel: ``res`` = M ``vec``, both float64
    C-contiguous arrays of ``model.nv``; the addresses come from :func:`addresses`.
    """
    arrays = (res, vec)
    if not all(isinstance(a, types.Array) and a.dtype == types.float64 and a.layout == "C"
               for a in arrays):  # fmt: skip
        return None
    sig = types.void(types.int64, types.int64, types.int64, res, vec)

    def codegen(context, builder, signature, args):
        function, model, data, res, vec = args
        f64_p, void_p = ir.DoubleType().as_pointer(), ir.IntType(8).as_pointer()
        c_type = ir.FunctionType(ir.VoidType(), [void_p, void_p, f64_p, f64_p])
        builder.call(
            builder.inttoptr(function, c_type.as_pointer()),
            [builder.inttoptr(model, void_p), builder.inttoptr(data, void_p),
             _pointer(context, builder, signature.args[3], res),
             _pointer(context, builder, signature.args[4], vec)],
        )  # fmt: skip
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def geom_distance(typingctx, function, model, data, geom_a, geom_b, distmax):
    """``mj_geomDistance(model, data, geom_a, geom_b, distmax, NULL)`` [m] in a kernel;
    the addresses come from :func:`addresses`, the geoms are int64.
    """
    sig = types.float64(types.int64, types.int64, types.int64, types.int64, types.int64,
                        types.float64)  # fmt: skip

    def codegen(context, builder, signature, args):
        function, model, data, geom_a, geom_b, distmax = args
        f64, i32, void_p = ir.DoubleType(), ir.IntType(32), ir.IntType(8).as_pointer()
        c_type = ir.FunctionType(f64, [void_p, void_p, i32, i32, f64, f64.as_pointer()])
        c_function = builder.inttoptr(function, c_type.as_pointer())
        return builder.call(
            c_function,
            [builder.inttoptr(model, void_p), builder.inttoptr(data, void_p),
             builder.trunc(geom_a, i32), builder.trunc(geom_b, i32), distmax,
             ir.Constant(f64.as_pointer(), None)],
        )  # fmt: skip

    return sig, codegen
