"""What the compiled kernels share: the array type, the package's ``njit`` and :func:`unmanaged`.

``njit`` is numba's decorator with one default changed: ``error_model="numpy"``. A float
division by zero then gives inf or NaN (IEEE 754) instead of raising ``ZeroDivisionError``, which
the integrators report as a divergence (``SimulationDivergedError``) like any other non-finite
state; the results are otherwise bit for bit those of numba's default, and the kernels skip a
branch per division. numba compiles a ``prange`` body, and what it calls for the first time, with
this model anyway, so before a kernel's error behaviour depended on which caller compiled it
first; now it is the same for every caller.

numba ships no type information, so for mypy its ``njit`` would be ``Any`` and every kernel
untyped where it is called; the stub below tells mypy that ``@njit(cache=True)`` and
``njit(function)`` return the function with its own signature, so calls between kernels are
checked too. numba ignores annotations.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeAlias, TypeVar, overload

import numpy as np
from numpy.typing import NDArray

#: A float64 array of any shape: the packed state, parameter and road vectors, matrices and
#: the output buffers the kernels fill in place.
FloatArray: TypeAlias = NDArray[np.float64]

_Array = TypeVar("_Array", bound=np.ndarray)

if TYPE_CHECKING:
    _Function = TypeVar("_Function", bound=Callable[..., Any])

    @overload
    def njit(function: _Function, /) -> _Function: ...
    @overload
    def njit(
        *, cache: bool = ..., error_model: str = ..., parallel: bool = ..., inline: str = ...
    ) -> Callable[[_Function], _Function]: ...
    def njit(*args: Any, **options: Any) -> Any: ...

    def unmanaged(array: _Array) -> _Array: ...

else:
    import numba
    from numba.core import cgutils
    from numba.extending import intrinsic

    def njit(*args: Any, **options: Any) -> Any:
        """numba's ``njit`` with ``error_model="numpy"`` unless the caller gives one."""
        options.setdefault("error_model", "numpy")
        return numba.njit(*args, **options)

    def _same_array(array: Any) -> Any:
        """``unmanaged`` when numba's JIT is off (``NUMBA_DISABLE_JIT=1``): the array itself."""
        return array

    @intrinsic
    def _unmanaged(typingctx: Any, array: Any) -> Any:
        """The same array (data, shape, strides) without numba's reference count.

        Inside a kernel every view (``x[:n]``, ``work[k:k + n].reshape(...)``, ``cars[i]``)
        increments and decrements its parent's reference count with atomic operations; in the
        control step these were a third of the time. A view of an unmanaged array carries no
        count, so the views cost nothing. The caller keeps the original alive for as long as
        the alias is used: use it only on a kernel's arguments, and never return it or store it.
        (numba's ``prange`` bodies receive their arrays this way, too.)
        """
        if not isinstance(array, numba.types.Array):
            return None

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            source = context.make_array(array)(context, builder, value=args[0])
            alias = context.make_array(array)(context, builder)
            alias.meminfo = cgutils.get_null_value(alias.meminfo.type)
            alias.parent = cgutils.get_null_value(alias.parent.type)
            alias.nitems = source.nitems
            alias.itemsize = source.itemsize
            alias.data = source.data
            alias.shape = source.shape
            alias.strides = source.strides
            return alias._getvalue()

        return array(array), codegen

    unmanaged = _same_array if numba.config.DISABLE_JIT else _unmanaged


__all__ = ["FloatArray", "njit", "unmanaged"]
