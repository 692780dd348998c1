"""The package's ``njit`` (numpy error model) and the ``unmanaged`` alias of the kernels."""

from __future__ import annotations

import numpy as np
import pytest

from qcar_gym.model.compiled import njit, unmanaged


@njit
def _ratio(a: float, b: float) -> float:
    return a / b


@njit
def _scale_rows_through_alias(matrix: np.ndarray, factor: float) -> float:
    alias = unmanaged(matrix)
    total = 0.0
    for i in range(alias.shape[0]):
        row = alias[i]  # a view of the alias: no reference count
        for j in range(row.shape[0]):
            row[j] *= factor
            total += row[j]
    return total


@njit
def _alias_shape_and_strides(array: np.ndarray) -> tuple[int, int, int, int]:
    alias = unmanaged(array)
    return alias.shape[0], alias.shape[1], alias.strides[0], alias.strides[1]


def test_division_by_zero_gives_ieee_values_not_an_exception():
    assert _ratio(1.0, 0.0) == np.inf
    assert _ratio(-1.0, 0.0) == -np.inf
    assert np.isnan(_ratio(0.0, 0.0))
    assert _ratio(3.0, 4.0) == 0.75


def test_unmanaged_is_the_same_memory():
    matrix = np.arange(12.0).reshape(3, 4)
    expected = 2.0 * np.arange(12.0)
    assert _scale_rows_through_alias(matrix, 2.0) == pytest.approx(expected.sum())
    np.testing.assert_array_equal(matrix, expected.reshape(3, 4))  # written through the alias


def test_unmanaged_keeps_shape_and_strides_of_a_view():
    base = np.zeros((6, 10))
    view = base[::2, 1:4]  # non-contiguous
    assert _alias_shape_and_strides(view) == (3, 3, view.strides[0], view.strides[1])


def test_unmanaged_refuses_what_is_not_an_array():
    from numba.core.errors import TypingError

    @njit
    def alias_of_a_number(x: float) -> float:
        return unmanaged(x)

    with pytest.raises(TypingError):
        alias_of_a_number(1.0)


def test_the_env_runs_with_numba_jit_disabled(tmp_path):
    """NUMBA_DISABLE_JIT=1 (debugging, coverage): ``unmanaged`` is then the array itself."""
    import os
    import subprocess
    import sys

    script = (
        "import gymnasium as gym, numpy as np, qcar_gym\n"
        "env = gym.make(qcar_gym.ENV_ID, road='flat'); env.reset(seed=0)\n"
        "obs = [env.step(np.array([0.2], np.float32))[0] for _ in range(3)]\n"
        "v = qcar_gym.make_batched_vec_env(2, seed=0, road='flat'); v.reset()\n"
        "v.step(np.zeros((2, 1), np.float32))\n"
        "print(np.isfinite(obs).all())\n"
    )
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1", "QCAR_GYM_NUMBA_CACHE": "0"}
    result = subprocess.run(
        [sys.executable, "-c", script], env=env, cwd=tmp_path, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip() == "True"
