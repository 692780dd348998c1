"""solve_in_place (the kernels' small dense solver) against numpy.linalg.solve."""

from __future__ import annotations

import numpy as np
import pytest

from qcar_gym.model.linalg import solve_in_place


def _well_conditioned(rng: np.random.Generator, n: int) -> np.ndarray:
    """A random n×n matrix with singular values in [1, 10] (condition number <= 10)."""
    u, _ = np.linalg.qr(rng.standard_normal((n, n)))
    v, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return u @ np.diag(rng.uniform(1.0, 10.0, n)) @ v.T


@pytest.mark.parametrize("seed", range(20))
@pytest.mark.parametrize(("n", "m"), [(5, 1), (6, 2), (6, 6)])
def test_matches_numpy_on_random_well_conditioned_systems(seed, n, m):
    rng = np.random.default_rng(seed)
    a = _well_conditioned(rng, n)
    b = rng.standard_normal((n, m))
    expected = np.linalg.solve(a, b)
    a_work, x = a.copy(), b.copy()
    solve_in_place(a_work, x)
    np.testing.assert_allclose(x, expected, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(a @ x, b, rtol=0.0, atol=1e-12)


def test_pivots_on_a_zero_leading_entry():
    """A permutation of the identity: without row exchanges the first pivot would be 0."""
    a = np.eye(6)[[3, 0, 5, 1, 2, 4]] * np.arange(1.0, 7.0)[:, None]
    b = np.arange(12.0).reshape(6, 2)
    expected = np.linalg.solve(a, b)
    x = b.copy()
    solve_in_place(a.copy(), x)
    np.testing.assert_allclose(x, expected, rtol=0.0, atol=1e-14)


def test_pivots_on_the_largest_entry_for_accuracy():
    """A tiny leading entry: elimination without partial pivoting loses every digit here."""
    a = np.array([[1e-20, 1.0], [1.0, 1.0]])
    b = np.array([[1.0], [2.0]])
    x = b.copy()
    solve_in_place(a.copy(), x)
    np.testing.assert_allclose(x[:, 0], [1.0, 1.0], rtol=1e-15)


def test_exactly_singular_matrix_gives_non_finite_entries():
    """An exactly zero pivot: no exception (numpy's error model), non-finite entries that the
    integrators' plausibility check turns into a divergence, as the docstring says."""
    a = np.array([[1.0, 2.0, 0.0], [2.0, 4.0, 0.0], [0.0, 0.0, 1.0]])
    b = np.ones((3, 1))
    solve_in_place(a, b)
    assert not np.all(np.isfinite(b))


@pytest.mark.parametrize("seed", range(50))
def test_the_unrolled_6x2_solve_is_the_general_one_bit_for_bit(seed):
    from qcar_gym.model.linalg import solve_6x2_in_place

    rng = np.random.default_rng(seed)
    a = rng.standard_normal((6, 6)) * rng.uniform(1e-3, 1e3, 6)  # rows of every scale: pivoting
    a[rng.integers(6), rng.integers(6)] = 0.0
    b = rng.standard_normal((6, 2))
    general_a, general_b = a.copy(), b.copy()
    solve_in_place(general_a, general_b)
    fixed_a, fixed_b = a.copy(), b.copy()
    solve_6x2_in_place(fixed_a, fixed_b)
    assert fixed_b.tobytes() == general_b.tobytes()
    assert fixed_a.tobytes() == general_a.tobytes()
