"""Aggregate statistics of many stops or runs: the interquartile mean and its confidence interval.

Following Agarwal et al., "Deep Reinforcement Learning at the Edge of the Statistical Precipice"
(NeurIPS 2021, the method of the rliable library): the interquartile mean (IQM, the mean of the
middle 50 % of the scores, :func:`scipy.stats.trim_mean` with 25 % cut at each end) is robust to
an outlier stop yet uses half of the data, and its 95 % confidence interval comes from a
stratified bootstrap: every resample draws, with replacement, as many scores *within each
stratum* (a grid cell: surface × speed × road, or a task) as the stratum has, so that every
stratum keeps its weight; the interval is the 2.5 and 97.5 % percentiles of the resampled IQMs.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import trim_mean

#: The share cut from each end for the interquartile mean.
IQM_CUT = 0.25
#: Resamples of the bootstrap (rliable's default is 2000 for the IQM; 5000 keeps the
#: percentiles' Monte Carlo error below 1e-4 of d/d_ideal on the grid).
BOOTSTRAP_RESAMPLES = 5000
CONFIDENCE = 0.95


def iqm(scores: Sequence[float] | np.ndarray) -> float:
    """Interquartile mean of ``scores`` (at least one finite value); ``ValueError`` otherwise."""
    values = np.asarray(scores, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        raise ValueError("the interquartile mean needs at least one finite score")
    return float(trim_mean(values, IQM_CUT))


@dataclass(frozen=True)
class Interval:
    """A point estimate with its confidence interval: ``low <= value <= high`` (usually)."""

    value: float
    low: float
    high: float

    def as_dict(self) -> dict[str, float]:
        return {"value": self.value, "ci_low": self.low, "ci_high": self.high}

    def __str__(self) -> str:
        return f"{self.value:.3f} [{self.low:.3f}, {self.high:.3f}]"


def stratified_bootstrap(
    scores: Sequence[float] | np.ndarray,
    strata: Sequence[Hashable],
    *,
    statistic: str = "iqm",
    resamples: int = BOOTSTRAP_RESAMPLES,
    confidence: float = CONFIDENCE,
    seed: int = 0,
) -> Interval:
    """``statistic`` ("iqm" or "mean") of ``scores`` with its stratified-bootstrap percentile
    interval; ``strata[i]`` is the stratum of ``scores[i]``.

    Deterministic for a given ``seed``. Raises ``ValueError`` for mismatched lengths, a
    non-finite score, fewer than 2 resamples or a confidence outside (0, 1).
    """
    values = np.asarray(scores, dtype=float)
    if values.ndim != 1 or values.size == 0 or len(strata) != values.size:
        raise ValueError(
            f"scores (shape {values.shape}) and strata (length {len(strata)}) must be two "
            "non-empty sequences of the same length"
        )
    if not np.all(np.isfinite(values)):
        raise ValueError("every score of the bootstrap must be finite")
    if statistic not in ("iqm", "mean"):
        raise ValueError(f"statistic = {statistic!r}; allowed: ['iqm', 'mean']")
    if resamples < 2:
        raise ValueError(f"resamples = {resamples!r} must be at least 2")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence = {confidence!r} must lie in (0, 1)")
    groups: dict[Hashable, list[int]] = {}
    for i, stratum in enumerate(strata):
        groups.setdefault(stratum, []).append(i)
    rng = np.random.default_rng(seed)
    # one (resamples, n) index matrix: each stratum's columns resample within the stratum
    index = np.empty((resamples, values.size), dtype=np.intp)
    column = 0
    for members in groups.values():
        pick = rng.integers(0, len(members), size=(resamples, len(members)))
        index[:, column : column + len(members)] = np.asarray(members)[pick]
        column += len(members)
    samples = values[index]
    if statistic == "iqm":
        estimates = trim_mean(samples, IQM_CUT, axis=1)
        point = iqm(values)
    else:
        estimates = samples.mean(axis=1)
        point = float(values.mean())
    tail = 50.0 * (1.0 - confidence)
    low, high = np.percentile(estimates, [tail, 100.0 - tail])
    return Interval(point, float(low), float(high))
