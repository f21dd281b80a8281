"""Goal GAN (Florensa et al. 2018, Sec. 4.2-4.3, Algorithm 1): goals from a GAN trained on GOID labels."""

from __future__ import annotations

import numpy as np

from sb3_goalgan.goalgan.gan import GoalGAN
from sb3_goalgan.goalgan.labels import GOID
from sb3_goalgan.goalgan.samplers.base import GoalSampler, register_sampler


@register_sampler
class GoalGANSampler(GoalSampler):
    """Fresh GAN goals plus Gaussian noise (brought into the goal box: the callback's ``out_of_bounds``), and a
    share ``buffer_fraction`` replayed from the GOID goal buffer.

    The GAN (``callback.gan``) is fitted at the start to goals the untrained policy reaches (Sec. 4.3) and then
    trained every outer iteration on the labelled goals, GOID ones as positives (Eq. 4-5); GOID goals join the goal
    buffer. With no GOID goal the update is skipped and logged (``curriculum/gan_skipped``).
    """

    name = "goalgan"
    uses_labels = True
    follows_frontier = True

    def setup(self) -> None:
        cb = self.callback
        if cb.gan is None:
            cb.gan = GoalGAN(cb.adapter.goal_low, cb.adapter.goal_high, seed=cb.seed, **cb.gan_kwargs)

    def initialise(self) -> None:
        cb = self.callback
        assert cb.gan is not None
        achieved = cb._achieved_goals_of_current_policy(cb.init_episodes)
        cb._check_gan_losses(cb.gan.pretrain(achieved, cb.init_gan_iterations), "pretraining")

    def positives(self, labels: np.ndarray) -> np.ndarray:
        """The GAN's binary labels: 1 for GOID goals (``goid_labels``)."""
        return (labels == GOID).astype(np.float32)

    def update(self, goals: np.ndarray, labels: np.ndarray) -> dict[str, float]:
        cb = self.callback
        assert cb.gan is not None and cb.buffer is not None
        positive = self.positives(labels)
        if positive.sum() == 0:
            cb.logger.record("curriculum/gan_skipped", 1)
            if cb.verbose:
                print(f"[GoalGAN] iteration {cb.iteration}: no GOID goal, GAN update skipped")
            return {"d_loss": np.nan, "g_loss": np.nan}
        losses = cb.gan.train(goals, positive, cb.gan_iterations)
        cb._check_gan_losses(losses, f"iteration {cb.iteration}")
        cb.buffer.add(goals[positive > 0])
        return losses

    def generate(self, n: int, noise_std: float) -> np.ndarray:
        """``n`` GAN goals plus Gaussian noise of ``noise_std`` (in units of ``callback.goal_noise_scale``),
        not clipped."""
        cb = self.callback
        assert cb.gan is not None and cb.buffer is not None
        new = cb.gan.sample(n)
        return self.perturbed(new, noise_std, self._noise_scale(new)) if noise_std > 0 else new

    def _noise_scale(self, generated: np.ndarray) -> np.ndarray:
        """Per-dimension unit of the goal noise (``callback.goal_noise_scale``)."""
        cb = self.callback
        assert cb.buffer is not None
        if cb.goal_noise_scale == "spread":
            return (cb.buffer.goals if len(cb.buffer) >= 2 else generated).std(axis=0)
        return 0.5 * (cb.adapter.goal_high - cb.adapter.goal_low)

    def sample(self, n: int) -> np.ndarray:
        cb = self.callback
        assert cb.buffer is not None
        n_old = min(int(round(cb.buffer_fraction * n)), len(cb.buffer))
        goals = np.concatenate([self.generate(n - n_old, cb.goal_noise_std), cb.buffer.sample(n_old)])
        return self.into_box(goals)

    def candidates(self, n: int, noise_std: float) -> np.ndarray:
        """Candidates of a stalled curriculum: GAN goals and goal-buffer goals (the frontier found so far) in the
        proportions of :meth:`sample`, all with noise of ``noise_std`` (in ``goal_noise_scale`` units), in the box."""
        cb = self.callback
        assert cb.buffer is not None
        n_old = min(int(round(cb.buffer_fraction * n)), len(cb.buffer))
        goals = self.generate(n - n_old, noise_std)
        if n_old:
            old = self.perturbed(cb.buffer.sample(n_old), noise_std, self._noise_scale(goals))
            goals = np.concatenate([goals, old])
        return self.into_box(goals)
