"""Batched vector env: many quarter cars stepped in one compiled, parallel call."""

from qcar_gym.vector.batched import BatchedQuarterCarVecEnv

__all__ = ["BatchedQuarterCarVecEnv"]
