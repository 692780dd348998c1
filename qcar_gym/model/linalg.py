"""Small dense linear solves for the compiled kernels (5×5 and 6×6 systems)."""

from __future__ import annotations

from qcar_gym.model import layout as L
from qcar_gym.model.compiled import FloatArray, njit


@njit(inline="always")
def _eliminate(a: FloatArray, b: FloatArray, n: int, m: int) -> None:
    """Gaussian elimination with partial pivoting of the n×n ``a`` and n×m ``b`` (see
    :func:`solve_in_place`); inlined into each caller, so a caller that passes constant sizes
    gets loops unrolled for them, with the same operations in the same order."""
    for col in range(n):
        pivot = col
        best = abs(a[col, col])
        for row in range(col + 1, n):
            if abs(a[row, col]) > best:
                best = abs(a[row, col])
                pivot = row
        if pivot != col:
            for j in range(n):
                a[col, j], a[pivot, j] = a[pivot, j], a[col, j]
            for j in range(m):
                b[col, j], b[pivot, j] = b[pivot, j], b[col, j]
        inv = 1.0 / a[col, col]
        for row in range(col + 1, n):
            factor = a[row, col] * inv
            if factor != 0.0:
                for j in range(col + 1, n):
                    a[row, j] -= factor * a[col, j]
                for j in range(m):
                    b[row, j] -= factor * b[col, j]
    for col in range(n - 1, -1, -1):
        inv = 1.0 / a[col, col]
        for j in range(m):
            acc = b[col, j]
            for k in range(col + 1, n):
                acc -= a[col, k] * b[k, j]
            b[col, j] = acc * inv


@njit(cache=True)
def solve_in_place(a: FloatArray, b: FloatArray) -> None:
    """Solve A X = B by Gaussian elimination with partial pivoting, overwriting both.

    ``a`` is n×n, ``b`` is n×m; on return ``b`` holds X and ``a`` is destroyed. A nearly
    singular matrix yields huge entries in ``b`` and an exactly zero pivot non-finite ones
    (numpy's error model: 1/0 is inf, no exception), which the integrators report as a
    divergence (``SimulationDivergedError``), also inside the parallel batch kernel.
    """
    _eliminate(a, b, a.shape[0], b.shape[1])


@njit(cache=True)
def solve_6x2_in_place(a: FloatArray, b: FloatArray) -> None:
    """:func:`solve_in_place` for a 6×6 ``a`` and a 6×2 ``b`` (the joint step's system): the
    same result, bit for bit, with the loops unrolled for these sizes (10 % of a control step).
    Shapes are not checked: the caller passes its 6×6 and 6×2 work arrays."""
    _eliminate(a, b, L.N_COORDINATES, 2)
