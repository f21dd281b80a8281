"""Intervals over seeds: how the benchmarks and their figures say how sure a mean is."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def bootstrap_ci(
    values: Sequence[float] | np.ndarray, n_boot: int = 10_000, level: float = 0.95, seed: int = 0
) -> tuple[np.ndarray | float, np.ndarray | float]:
    """Percentile bootstrap interval of the mean over the first axis (seeds).

    ``values`` of shape ``(n_seeds,)`` gives two floats; ``(n_seeds, n_points)`` gives two arrays, one interval per
    column, all from the same resamples of the seeds (so a curve's band is one bootstrap, not one per point). With
    one seed the interval is that seed's value: there is nothing to resample.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.ndim not in (1, 2) or len(values) == 0:
        raise ValueError(f"bootstrap_ci: values must have shape (n_seeds,) or (n_seeds, n_points), got {values.shape}")
    if len(values) == 1:
        low, high = values[0], values[0]
    else:
        rng = np.random.default_rng(seed)
        picks = rng.integers(len(values), size=(n_boot, len(values)))
        means = values[picks].mean(axis=1)
        alpha = (1.0 - level) / 2
        low, high = np.quantile(means, alpha, axis=0), np.quantile(means, 1 - alpha, axis=0)
    if values.ndim == 1:
        return float(low), float(high)
    return np.asarray(low), np.asarray(high)
