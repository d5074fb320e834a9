r"""numpy's dot products of two 3-vectors, to the bit, inside compiled kernels.

numpy computes ``a @ b`` of float64 vectors with OpenBLAS's ``ddot``, whose loop for
short vectors is a chain of fused multiply-adds:
:math:`\mathrm{fma}(a_2, b_2, \mathrm{fma}(a_1, b_1, a_0 b_0))`. A kernel that sums the
three products instead rounds twice more, and differs in the last bit for about a third
of all inputs. That is enough to change a closed-loop trajectory from the first saturated
command on, so code moved from numpy into a kernel uses :func:`dot3` where numpy used
``@`` or ``np.linalg.norm`` (:math:`\sqrt{a \cdot a}`), and the episode records stay what
they were.

``np.einsum`` sums the same three products in another order: its SIMD loop adds the
lanes :math:`(a_0 b_0, a_1 b_1)` and :math:`(a_2 b_2, 0)`, then the two lanes, so
:math:`(a_0 b_0 + a_2 b_2) + a_1 b_1` (:func:`einsum_dot3`). ``tests/test_numpy_dot.py``
checks both equalities on random vectors of every magnitude, so a host whose numpy sums
otherwise says so.
"""

from __future__ import annotations

from llvmlite import ir
from numba import njit, types
from numba.core.extending import intrinsic


@intrinsic
def fma(typingctx, a, b, c):
    """:math:`a b + c` with one rounding (LLVM's ``llvm.fma.f64``), in a kernel."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        f64 = ir.DoubleType()
        llvm_fma = builder.module.declare_intrinsic(
            "llvm.fma", [f64], ir.FunctionType(f64, [f64, f64, f64])
        )
        return builder.call(llvm_fma, args)

    return sig, codegen


@njit(cache=True, inline="always")
def dot3(a0, a1, a2, b0, b1, b2):  # pragma: no cover  (compiled)
    """The ``a @ b`` of numpy for the 3-vectors ``a``, ``b`` given by their components."""
    return fma(a2, b2, fma(a1, b1, a0 * b0))


@njit(cache=True, inline="always")
def einsum_dot3(a0, a1, a2, b0, b1, b2):  # pragma: no cover  (compiled)
    """The ``np.einsum("...k,...k->...", a, b)`` of numpy for 3-vectors, by components."""
    return (a0 * b0 + a2 * b2) + a1 * b1
