"""How the curriculum estimates each goal's success: the labelers, one class per source behind one registry.

Florensa et al. (ICML 2018), Sec. 4.1: a goal is of intermediate difficulty (GOID) when the current policy's success
at it lies in [R_min, R_max] (Eq. 3). The success can be estimated

- ``"episodes"``: from the training episodes that targeted the goal (free; 0, 1/2 or 1 from a goal's few attempts);
- ``"rollouts"``: from ``n_rollouts`` extra rollouts per goal in the label env (counted as env steps);
- ``"both"``: the two pooled;
- ``"predictor"``: the success model's estimate
  (:class:`~sb3_goalgan.goalgan.success_model.KernelSuccessModel`), which pools the training episodes of nearby
  goals, so that labels are graded rather than 0 / 1/2 / 1, at no env step;
- ``"critic"``: the learner's value of each goal from the start state, mapped to a success probability by a
  logistic fit to the recent episode outcomes (:mod:`~sb3_goalgan.goalgan.critic_labels`), also free.

Every labeler keeps the success model, trained on every finished training episode (and labelling rollout) whatever
its source, logs it (``curriculum/success_model_mean``, ``curriculum/success_model_bandwidth``; where rollouts run,
its Brier score against them, ``curriculum/success_model_brier``) and rates the guards' candidates with it
(:meth:`Labeler.predict`; the critic labeler with the calibrated critic). A labeler sees the curriculum through its
:class:`~sb3_goalgan.goalgan.context.CurriculumContext`, never the callback. Methods that do not choose goals by
label (the baselines) are labelled from their training episodes alone, whatever the labeler (free, for the logs).
"""

from __future__ import annotations

import inspect
from typing import Any, ClassVar

import numpy as np

from sb3_goalgan.goalgan.critic_labels import PlattCalibration, has_critic
from sb3_goalgan.goalgan.labels import success_per_goal
from sb3_goalgan.goalgan.parts import Part, PartSpec, Registry, check_keys
from sb3_goalgan.goalgan.success_model import KernelSuccessModel, brier_score

Records = list[dict[str, np.ndarray]]


class Labeler(Part):
    """How one label source estimates the success of a goal set.

    :param success_model_kwargs: passed to :class:`~sb3_goalgan.goalgan.success_model.KernelSuccessModel`
        (``bandwidth``, a number or ``"cv"``, ``max_records``, ``prior_weight``, ``prior_mean``, ``min_support``)
    """

    #: Whether the label history gets the success model's statistics (the sources that label by a model).
    detailed_history: ClassVar[bool] = False

    def __init__(self, success_model_kwargs: dict[str, Any] | None = None):
        kwargs = dict(success_model_kwargs or {})
        valid = tuple(p for p in inspect.signature(KernelSuccessModel).parameters if p not in ("goal_low", "goal_high"))
        check_keys(kwargs, valid, f"labeler {self.name!r}: success_model_kwargs")
        self.success_model_kwargs = kwargs
        self.ctx = None
        self.success_model: KernelSuccessModel | None = None
        #: Whether the method labels by this source (else from its training episodes: the baselines).
        self.active = True
        #: The last estimate's statistics, logged as ``curriculum/<key>``.
        self.stats: dict[str, float] = {}

    def setup(self, active: bool) -> None:
        """Build the success model (``context.adapter`` is set); ``active``: the method labels by this source."""
        self.active = active
        adapter = self.context.adapter
        assert adapter is not None
        if self.success_model is None:
            self.success_model = KernelSuccessModel(adapter.goal_low, adapter.goal_high, **self.success_model_kwargs)

    # -- estimates -----------------------------------------------------------------------------------------------
    def estimate(self, goals: np.ndarray, records: Records) -> np.ndarray:
        """Success rate per goal (NaN where nothing is known), from the episodes just finished (``records``) and
        whatever else the source uses.

        Every episode outcome trains the success model first; its predictions for ``goals`` are logged.
        """
        model = self.success_model
        assert model is not None
        n = len(goals)
        if records:
            model.add(np.concatenate([r["goal"] for r in records]), np.concatenate([r["success"] for r in records]))
        predicted = model.predict(goals) if n else np.zeros(0)
        self.stats = {
            "success_model_mean": float(predicted.mean()) if n else float("nan"),
            "success_model_records": float(len(model)),
            "success_model_bandwidth": model.current_bandwidth,
        }
        if not self.active:
            wins, tries = self._episode_counts(n, records)
            return _rate(wins, tries)
        return self.label(goals, records, predicted)

    def label(self, goals: np.ndarray, records: Records, predicted: np.ndarray) -> np.ndarray:
        """This source's success estimate of ``goals`` (``predicted``: the success model's, before any rollout)."""
        raise NotImplementedError

    def predict(self, goals: np.ndarray) -> np.ndarray:
        """Estimated success per goal at no env step (the guards rate their candidates by it): the success model."""
        assert self.success_model is not None
        return self.success_model.predict(goals)

    @staticmethod
    def _episode_counts(n: int, records: Records) -> tuple[np.ndarray, np.ndarray]:
        """Successes and attempts per goal of the current set (of ``n``) in the finished training episodes."""
        ids = np.concatenate([r["goal_id"] for r in records]) if records else np.zeros(0, np.int64)
        ok = np.concatenate([r["success"] for r in records]) if records else np.zeros(0, bool)
        valid = (ids >= 0) & (ids < n)
        rate, counts = success_per_goal(ids[valid], ok[valid], n)
        return np.zeros(n) + np.nan_to_num(rate) * counts, np.zeros(n) + counts

    def _rollout_counts(self, goals: np.ndarray, predicted: np.ndarray, n_rollouts: int,
                        deterministic: bool) -> np.ndarray:
        """Success rates of ``goals`` from ``n_rollouts`` rollouts each; the success model is scored against them
        (before they are added to it)."""
        assert self.success_model is not None
        observed = self.context.rollout_success(goals, n_rollouts, deterministic)
        self.stats["success_model_brier"] = brier_score(predicted, observed)
        self.stats["success_model_observed_mean"] = float(observed.mean()) if len(goals) else float("nan")
        self.success_model.add(goals, observed, n_rollouts)
        return observed

    # -- persistence ---------------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {"success_model": None if self.success_model is None else self.success_model.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("success_model") is not None:
            assert self.success_model is not None
            self.success_model.load_state_dict(state["success_model"])


def _rate(wins: np.ndarray, tries: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(tries > 0, wins / np.maximum(tries, 1), np.nan)


def _check_rollouts(name: str, n_rollouts: int) -> int:
    if int(n_rollouts) < 1:
        raise ValueError(f"labeler {name!r} labels from rollouts: it needs n_rollouts >= 1, got {n_rollouts}")
    return int(n_rollouts)


#: The registered labelers.
REGISTRY: Registry[Labeler] = Registry("labeler", Labeler)
#: Registered labelers by name, in registration order.
LABELERS: dict[str, type[Labeler]] = REGISTRY.classes
register_labeler = REGISTRY.register


def make_labeler(spec: PartSpec) -> Labeler:
    """The labeler of a spec: a name, ``{"name": ..., **kwargs}`` or an instance.

    :raises ValueError: unknown labeler or argument (with the closest valid one)
    """
    return REGISTRY.build(spec)


@register_labeler
class EpisodesLabeler(Labeler):
    """From the training episodes that targeted each goal (free)."""

    name = "episodes"

    def label(self, goals: np.ndarray, records: Records, predicted: np.ndarray) -> np.ndarray:
        wins, tries = self._episode_counts(len(goals), records)
        return _rate(wins, tries)


@register_labeler
class RolloutsLabeler(Labeler):
    """From ``n_rollouts`` extra rollouts per goal in the label env (counted as env steps).

    :param n_rollouts: rollouts per goal, at least 1
    :param deterministic: whether the rollouts use the deterministic policy (the original code labels with the
        stochastic training policy)
    :param success_model_kwargs: see :class:`Labeler`
    """

    name = "rollouts"

    def __init__(self, n_rollouts: int = 3, deterministic: bool = False,
                 success_model_kwargs: dict[str, Any] | None = None):
        super().__init__(success_model_kwargs)
        self.n_rollouts = _check_rollouts(self.name, n_rollouts)
        self.deterministic = bool(deterministic)

    def label(self, goals: np.ndarray, records: Records, predicted: np.ndarray) -> np.ndarray:
        observed = self._rollout_counts(goals, predicted, self.n_rollouts, self.deterministic)
        return _rate(observed * self.n_rollouts, np.zeros(len(goals)) + self.n_rollouts)


@register_labeler
class BothLabeler(RolloutsLabeler):
    """The training episodes' outcomes pooled with ``n_rollouts`` rollouts per goal (counted as env steps).

    :param n_rollouts: rollouts per goal, at least 1
    :param deterministic: whether the rollouts use the deterministic policy
    :param success_model_kwargs: see :class:`Labeler`
    """

    name = "both"

    def __init__(self, n_rollouts: int = 1, deterministic: bool = False,
                 success_model_kwargs: dict[str, Any] | None = None):
        super().__init__(n_rollouts, deterministic, success_model_kwargs)

    def label(self, goals: np.ndarray, records: Records, predicted: np.ndarray) -> np.ndarray:
        wins, tries = self._episode_counts(len(goals), records)
        observed = self._rollout_counts(goals, predicted, self.n_rollouts, self.deterministic)
        return _rate(wins + observed * self.n_rollouts, tries + self.n_rollouts)


@register_labeler
class PredictorLabeler(Labeler):
    """The success model's estimate (:meth:`KernelSuccessModel.estimate
    <sb3_goalgan.goalgan.success_model.KernelSuccessModel.estimate>`): graded labels pooled over nearby goals, free.

    :param success_model_kwargs: see :class:`Labeler` (``bandwidth="cv"``: its kernel width chosen by
        leave-one-goal-out cross-validation)
    """

    name = "predictor"
    detailed_history = True

    def label(self, goals: np.ndarray, records: Records, predicted: np.ndarray) -> np.ndarray:
        assert self.success_model is not None
        return self.success_model.estimate(goals)


@register_labeler
class CriticLabeler(Labeler):
    """The learner's critic value of each goal from the start state (``Q(s0, pi(s0, g), g)``, ``V(s0, g)`` for
    on-policy learners), mapped to a success probability by a logistic fit to the last ``calibration_records``
    episode outcomes, refitted every outer iteration (a learner with a critic only; the guards then rate their
    candidates by it too). Free.

    Two out-of-sample scores on the episodes that just finished: ``curriculum/critic_brier``, the last iteration's
    fit (with the current critic: it includes the critic's drift since), and ``curriculum/critic_brier_held_out``, a
    fit on the earlier outcomes only, with the current critic, which is how good the labels are on goals the fit has
    not seen.

    :param calibration_records: the most recent episode outcomes (of the success model's window) the critic's values
        are calibrated on, at least 1
    :param success_model_kwargs: see :class:`Labeler`
    """

    name = "critic"
    detailed_history = True

    def __init__(self, calibration_records: int = 2000, success_model_kwargs: dict[str, Any] | None = None):
        super().__init__(success_model_kwargs)
        if calibration_records < 1:
            raise ValueError(f"labeler 'critic': calibration_records must be >= 1, got {calibration_records}")
        self.calibration_records = int(calibration_records)
        #: Critic value -> success probability, refitted every outer iteration.
        self.calibration = PlattCalibration()

    def setup(self, active: bool) -> None:
        super().setup(active)
        model = self.context.model
        if active and not has_critic(model):
            raise ValueError(f"labeler 'critic' needs a learner with a critic (policy.critic or "
                             f"policy.predict_values); {type(model).__name__} has neither")

    def label(self, goals: np.ndarray, records: Records, predicted: np.ndarray) -> np.ndarray:
        ctx = self.context
        assert self.success_model is not None and ctx.adapter is not None
        stats = self.stats
        new_goals = np.concatenate([r["goal"] for r in records]) if records else np.zeros((0, ctx.adapter.goal_dim))
        observed = np.concatenate([r["success"] for r in records]).astype(np.float64) if records else np.zeros(0)
        past, outcomes, attempts = self.success_model.records()
        recent = slice(max(0, len(outcomes) - self.calibration_records), None)
        past, outcomes, attempts = past[recent], outcomes[recent], attempts[recent]
        # One critic pass from one start state for all three goal sets, so that the scores, the fit and the labels
        # all use the same s0 (each reset of the label env draws its own start).
        every_goal = np.concatenate([new_goals, past, goals]).astype(np.float64)
        all_values = ctx.goal_values(every_goal) if len(every_goal) else np.zeros(0)
        new_values, values, goal_values = np.split(all_values, [len(new_goals), len(new_goals) + len(past)])
        if len(observed) and self.calibration.n_fitted:
            before = self.calibration.predict(new_values)
            stats.update(critic_brier=brier_score(before, observed), critic_observed_mean=float(observed.mean()),
                         critic_predicted_mean=float(before.mean()))
        if len(outcomes):
            n_new = min(len(observed), len(outcomes))  # the newest records are these episodes (add appends)
            if 0 < n_new < len(outcomes):
                held_out = PlattCalibration().fit(values[:-n_new], outcomes[:-n_new], attempts[:-n_new])
                stats["critic_brier_held_out"] = brier_score(held_out.predict(values[-n_new:]), outcomes[-n_new:])
            self.calibration.fit(values, outcomes, attempts)
        success = self.calibration.predict(goal_values) if len(goals) else np.zeros(0)
        stats.update(critic_slope=self.calibration.slope, critic_records=float(self.calibration.n_fitted),
                     success_model_mean=float(success.mean()) if len(goals) else float("nan"))
        return success

    def predict(self, goals: np.ndarray) -> np.ndarray:
        """The calibrated critic's success estimate (the kernel success model's for a method that does not label)."""
        if not self.active:
            return super().predict(goals)
        return self.calibration.predict(self.context.goal_values(goals)) if len(goals) else np.zeros(0)

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "critic_calibration": self.calibration.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        if state.get("critic_calibration") is not None:
            self.calibration.load_state_dict(state["critic_calibration"])
