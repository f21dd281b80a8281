"""The paper's "GAN fit all" ablation (Florensa et al. 2018, Sec. 5.2): the GAN trained on every attempted goal."""

from __future__ import annotations

import numpy as np

from sb3_goalgan.goalgan.samplers.base import register_sampler
from sb3_goalgan.goalgan.samplers.goalgan import GoalGANSampler


@register_sampler
class FitAllSampler(GoalGANSampler):
    """Goal GAN without GOID labels: every attempted goal is a positive, so the GAN follows the goals it already
    generates instead of the frontier of intermediate difficulty. Labelled from training episodes (logs only)."""

    name = "fit_all"
    uses_labels = False

    def positives(self, labels: np.ndarray) -> np.ndarray:
        return np.ones(len(labels), dtype=np.float32)
