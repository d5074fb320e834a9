"""Compiled kernels called with their unchanging arguments bound once, in one object.

A call from Python into a numba kernel pays for every argument before the kernel's first
instruction: the dispatcher resolves each argument's type (~50 ns an array on this host)
and the compiled wrapper unpacks it (~75 ns an array). The QP filter's fixed part took 39
arrays: 11.3 µs a call, of which 6.7 went to its arguments. Most of a kernel's arrays are buffers
that stay the same object from one cycle to the next, so :func:`bind_kernel` packs them
once into a :class:`BoundArgs` (a numba StructRef, unpacked in constant time) and returns
the kernel's compiled entry point with that object bound as its first argument. The call
then skips the dispatcher and costs ~0.6 µs whatever the number of bound arrays.

Skipping the dispatcher skips its type check: the arguments passed at each call must have
exactly the types of the examples given to :func:`bind_kernel` (the same dtype and ndim;
arrays C-contiguous, aligned and writeable, ``a.flags.carray``; floats as floats). Every
caller validates its inputs before the call. The bound object holds references to its
arrays, so they live as long as it does; a buffer that is reallocated needs a new binding.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import numba
import numpy as np
from numba import njit
from numba.core import types
from numba.experimental import structref

from vfix.errors import InvalidInputError


@structref.register
class _BoundArgsType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class BoundArgs(structref.StructRefProxy):
    """A tuple of a kernel's arguments held by one native object; the kernel reads them
    as ``bound.args``.
    """

    def __new__(cls, args: tuple) -> BoundArgs:
        return _pack(args)  # compiled and cached, unlike the proxy's default constructor


structref.define_boxing(_BoundArgsType, BoundArgs)
structref.define_constructor(BoundArgs, _BoundArgsType, ["args"])


@njit(cache=True)
def _pack(args):  # pragma: no cover  (compiled)
    return BoundArgs(args)


def kernel_array(x: object) -> np.ndarray:
    """``x`` as a float64 array of the layout every bound kernel is compiled for (a copy
    unless it already is C-contiguous, aligned and writeable).

    Raises:
        TypeError, ValueError: ``x`` is not numbers (numpy's own errors).
    """
    a = np.asarray(x, dtype=float)
    return a if a.flags.carray else a.copy()


def caller_array(x: object) -> np.ndarray:
    """:func:`kernel_array` of an array a caller passed in: only int and float arrays (or
    sequences) pass, where numpy would drop a complex number's imaginary part with a
    mere warning, read ``True`` as 1 and the text "0.3" as 0.3 (the library's own arrays
    are real: they skip this check).

    Raises:
        TypeError, ValueError: ``x`` is not real numbers.
    """
    a = x if isinstance(x, np.ndarray) else np.asarray(x)
    if a.dtype.kind not in "fiu":
        raise TypeError(f"{a.dtype} values {x!r}: real numbers expected")
    return kernel_array(a)


def kernel_vector(x: object, size: int, what: str) -> np.ndarray:
    """:func:`kernel_array` of ``x``, checked to hold ``size`` numbers: a bound kernel
    reads exactly that many, and nothing checks them after this.

    Raises:
        InvalidInputError: ``x`` is not ``size`` numbers.
    """
    try:
        a = caller_array(x)
    except (TypeError, ValueError) as e:
        raise InvalidInputError(f"{what} must be {size} numbers, got {x!r}") from e
    if a.shape != (size,):
        raise InvalidInputError(f"{what} must be {size} numbers, got shape {a.shape}")
    return a


def bind_kernel(kernel, bound_args: tuple, *example: object) -> Callable:
    """``kernel(bound, *dynamic)`` with ``bound_args`` packed into ``bound``, as its compiled
    entry point for the types of ``example`` (compiled, or loaded from numba's cache, now).

    Args:
        kernel: A numba dispatcher whose first parameter receives the :class:`BoundArgs`.
        bound_args: The arguments bound once (buffers that stay the same objects).
        example: One value of each argument passed per call, of exactly the types every
            call passes (module docstring).

    Returns:
        ``run(*dynamic)``: calls the kernel; its types are not checked.
    """
    bound = BoundArgs(bound_args)
    signature = tuple(numba.typeof(a) for a in (bound, *example))
    kernel.compile(signature)
    return partial(kernel.overloads[signature].entry_point, bound)


class BoundKernels:
    """Base of a class whose kernels are bound to its own buffers (:func:`bind_kernel`).

    The bound objects hold native references and do not pickle, so a pickled or copied
    instance leaves out the attributes named in ``_bound_names`` and binds its own
    buffers again with :meth:`_bind` (which ``__init__`` calls too).
    """

    _bound_names: tuple[str, ...] = ()

    def _bind(self) -> None:
        raise NotImplementedError

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k not in self._bound_names}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind()
