"""Goal GAN curriculum as an SB3 callback (Florensa et al., ICML 2018, Algorithm 1).

Every outer iteration (``steps_per_iteration`` env steps of the learner):

1. estimate the success of every goal of the current set and label it GOID or not (the *labeler*,
   :mod:`~sb3_goalgan.goalgan.labelers`: from the training episodes, from extra rollouts counted as env steps, from a
   success model pooled over nearby goals, or from the learner's critic);
2. let the method learn from the labels (the *sampler*, :mod:`~sb3_goalgan.goalgan.samplers`: Goal GAN trains its
   GAN on them, skipped and logged when no goal is GOID, and adds the GOID goals to the goal buffer);
3. let the *guards* (:mod:`~sb3_goalgan.goalgan.guards`) claim their part of the next set (old goals replayed, a
   stalled set replaced, goals pushed out at a frontier that stopped spreading);
4. sample the next set (Goal GAN: 2/3 fresh GAN goals plus Gaussian noise, 1/3 from the buffer) and push it to every
   env copy with ``env_method("set_goals", ...)``.

The three kinds of parts each own their settings and see a narrow
:class:`~sb3_goalgan.goalgan.context.CurriculumContext`, never this callback; the callback keeps the outer loop, the
logging and save / load. What it does not get explicitly comes from a preset (:mod:`~sb3_goalgan.goalgan.presets`):
by default the one the package's results back for the learner's family, chosen when the callback is attached.

Observers (a goal-space picture per iteration, extra logs) subscribe with
:meth:`GoalGANCallback.add_iteration_listener`; the callback itself draws nothing
(:class:`sb3_goalgan.plotting.GoalSpacePlotCallback` is the picture, as a callback of its own).

The methods (``method``), the paper's first:

- ``goalgan``: the above;
- ``fit_all``: the GAN trained on every attempted goal, without GOID labels (the paper's ablation);
- ``uniform``: goals uniform over the goal-space box; ``uniform_feasible``: uniform over feasible goals;
- ``uniform_l2``: uniform goals with the reward ``-||achieved - desired||`` every step;
- ``oracle``: rejection sampling: uniform feasible goals kept when their estimated success is GOID,
  with the env steps of that estimation counted;
- ``mega``: a modern baseline, MEGA (Pitis et al., ICML 2020): the achieved goals of lowest estimated density that
  the learner's critic rates reachable (:class:`~sb3_goalgan.goalgan.samplers.MegaSampler`);
- ``env_goals``: no curriculum, the env's own goal distribution (an empty goal set, which the wrapper passes
  through), with coverage measured as for the others.
"""

from __future__ import annotations

import inspect
import os
import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_goalgan.goalgan.context import CurriculumContext
from sb3_goalgan.goalgan.critic_labels import has_critic, start_state_values
from sb3_goalgan.goalgan.gan import GoalGAN
from sb3_goalgan.goalgan.goal_buffer import GoalBuffer
from sb3_goalgan.goalgan.guards import GoalPlan, Guard, make_guards
from sb3_goalgan.goalgan.labelers import Labeler, make_labeler
from sb3_goalgan.goalgan.labels import GOID, TOO_EASY, TOO_HARD, check_success_bounds, difficulty_labels
from sb3_goalgan.goalgan.parts import PartSpec, check_keys, merge_spec, parse_spec
from sb3_goalgan.goalgan.presets import AUTO, check_preset, format_settings, learner_family, preset_settings
from sb3_goalgan.goalgan.samplers import GoalSampler, make_sampler, registered_methods
from sb3_goalgan.goalgan.success_model import KernelSuccessModel
from sb3_goalgan.goalgan.wrapper import GoalCurriculumWrapper
from sb3_goalgan.goals.base import check_goals, make_registered_env
from sb3_goalgan.goals.coverage import evaluate_coverage, predict_actions

#: The registered goal-sampling methods (:mod:`sb3_goalgan.goalgan.samplers`), the paper's first.
METHODS = registered_methods()
#: The GAN's keyword arguments (:class:`~sb3_goalgan.goalgan.gan.GoalGAN`) a callback's ``gan_kwargs`` may set.
GAN_KWARGS = tuple(p for p in inspect.signature(GoalGAN).parameters if p not in ("goal_low", "goal_high", "seed"))
#: The GAN's arguments that shape its networks (a saved GAN loads only into one of the same shape).
_GAN_SHAPE = ("noise_dim", "generator_hidden", "discriminator_hidden")

#: An outer-iteration listener: called as ``listener(callback, goid_fraction)`` (see
#: :meth:`GoalGANCallback.add_iteration_listener`).
IterationListener = Callable[["GoalGANCallback", float], None]


def check_gan_kwargs(gan_kwargs: dict[str, Any] | None) -> dict[str, Any]:
    """``gan_kwargs`` as a dict, or a ``ValueError`` naming an unknown key and the closest valid one."""
    if gan_kwargs is None:
        return {}
    if not isinstance(gan_kwargs, dict):
        raise TypeError(f"GoalGANCallback: gan_kwargs must be a dict, got {type(gan_kwargs).__name__}")
    check_keys(gan_kwargs, GAN_KWARGS, "GoalGANCallback gan_kwargs")
    return dict(gan_kwargs)


def _map_leaves(value: Any, leaf: Callable[[Any], Any]) -> Any:
    """``value`` with ``leaf`` applied to everything inside its dicts, lists and tuples."""
    if isinstance(value, dict):
        return {k: _map_leaves(v, leaf) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_map_leaves(v, leaf) for v in value)
    return leaf(value)


def _to_saved(value: Any) -> Any:
    """``value`` with every numpy array a tensor and every numpy scalar a Python number: what
    ``torch.load(weights_only=True)`` reads back without running code."""
    return _map_leaves(value, lambda v: th.from_numpy(np.array(v)) if isinstance(v, np.ndarray)
                       else v.item() if isinstance(v, np.generic) else v)


#: What ``torch.load(weights_only=True)`` may rebuild besides tensors and plain containers: plain numpy arrays and
#: scalars, as curriculum files of the earlier layout hold them (no class of the package, no code).
_NUMPY_SAFE_GLOBALS = [np._core.multiarray._reconstruct, np._core.multiarray.scalar, np.ndarray, np.dtype, bytes,
                       *{type(np.dtype(t)) for t in (np.float32, np.float64, np.int64, np.int32, np.uint32, np.uint8,
                                                     np.bool_)}]


def _legacy_parts(state: dict[str, Any]) -> dict[str, Any]:
    """A state of the earlier layout (the parts' state at the top level) in the parts' layout."""
    if "labeler" not in state:
        state["labeler"] = {"success_model": state.get("success_model"),
                            "critic_calibration": state.get("critic_calibration")}
    if "guards" not in state:
        state["guards"] = {"replay": {"old_goals": state.get("old_goals")},
                           "stall": {"count": state.get("stall_count", 0)},
                           "frontier": {"reach": state.get("frontier_reach", 0),
                                        "count": state.get("frontier_count", 0),
                                        "pushes": state.get("frontier_pushes", 0)}}
    return state


def _from_saved(value: Any) -> Any:
    """The inverse of :func:`_to_saved`: tensors back to numpy arrays (not for the GAN's torch state)."""
    return _map_leaves(value, lambda v: v.numpy() if isinstance(v, th.Tensor) else v)


def read_curriculum_file(path: str | os.PathLike) -> dict[str, Any]:
    """The state in a curriculum file (:meth:`GoalGANCallback.save`), read with ``torch.load(weights_only=True)``:
    tensors and plain containers (and the plain numpy arrays of files of the earlier layout, whose parts' state is
    moved into the parts' layout); no code runs.

    :raises ValueError: a file that is not loadable so, or not a curriculum (naming the file)
    """
    source = os.fspath(path)
    try:
        with th.serialization.safe_globals(_NUMPY_SAFE_GLOBALS):
            state = th.load(source, weights_only=True, map_location="cpu")
    except FileNotFoundError:
        raise
    except Exception as exc:  # weights_only refusals are UnpicklingError; damaged files many kinds
        raise ValueError(f"{source}: not a curriculum file loadable with torch.load(weights_only=True) "
                         f"({type(exc).__name__}: {exc})") from exc
    required = ("method", "gan", "buffer", "goals", "rng", "iteration", "curriculum_env_steps", "curriculum_seconds")
    if not isinstance(state, dict) or any(key not in state for key in required):
        missing = [k for k in required if not isinstance(state, dict) or k not in state]
        raise ValueError(f"{source}: not a GoalGANCallback curriculum (missing {missing})")
    return _legacy_parts(state)


class GoalGANCallback(BaseCallback):
    """Automatic goal curriculum for any SB3 learner whose env copies are wrapped in
    :class:`~sb3_goalgan.goalgan.wrapper.GoalCurriculumWrapper`.

    The curriculum is made of parts, each given by a *spec*: its registered name (``"mega"``), a dict with the name
    and the class's keyword arguments (``{"name": "mega", "n_candidates": 1000}``, what a YAML file writes) or an
    instance (``MegaSampler(n_candidates=1000)``). Whatever is left out (None) comes from the ``preset``; an argument
    given overrides it: a part spec of the same name as the preset's merges its keyword arguments into the preset's,
    another name replaces it, a list of guards replaces the preset's list (``guards=[]``: none), ``gan_kwargs`` keys
    replace the preset's keys. For example ``GoalGANCallback(method="goalgan")`` on SAC + HER gets the success-model
    labels, the stall guard and old-goal replay; ``GoalGANCallback(labeler={"name": "both", "n_rollouts": 3})``
    keeps the rest of the preset. The resolved settings are logged in one line when the callback is attached
    (:attr:`settings`) and saved with the curriculum.

    :param method: the sampler, a spec of one of :data:`METHODS` (Goal GAN or a baseline of the paper,
        :mod:`~sb3_goalgan.goalgan.samplers`), e.g. ``{"name": "goalgan", "goal_noise_std": 0.15}``
    :param labeler: how each goal's success is estimated, a spec of one of ``"episodes"``, ``"rollouts"``,
        ``"both"``, ``"predictor"``, ``"critic"`` (:mod:`~sb3_goalgan.goalgan.labelers`), e.g.
        ``{"name": "predictor", "success_model_kwargs": {"bandwidth": "cv"}}``. Goal GAN's only: the baselines,
        which do not choose goals by label, label from their training episodes (free, logged only)
    :param guards: a list of guard specs, ``"stall"``, ``"frontier"``, ``"replay"``
        (:mod:`~sb3_goalgan.goalgan.guards`), e.g. ``["stall", {"name": "replay", "fraction": 0.3}]``
    :param preset: where the unset arguments come from (:mod:`~sb3_goalgan.goalgan.presets`): ``"auto"`` (the
        learner family's preset, ``"on_policy"`` or ``"off_policy_her"``, chosen when the callback is attached),
        one of those two by name, or ``"paper"`` (the paper's settings: LSGAN a=-1, b=1, c=0, rollout labels)
    :param n_goals: size of the goal set pushed each outer iteration
    :param steps_per_iteration: learner env steps per outer iteration
    :param goid_range: ``(R_min, R_max)``, the success bounds of a goal of intermediate difficulty (paper: 0.1, 0.9)
    :param gan_kwargs: passed to :class:`~sb3_goalgan.goalgan.gan.GoalGAN` (:data:`GAN_KWARGS`: noise_dim, hidden
        sizes, the LSGAN targets a, b, c, lr, batch_size, device) by the GAN-based methods
    :param label_env: env for labelling / initial / oracle rollouts: a gym env (wrapped here if needed),
        an env id, or None to build one from the training env's spec
    :param adapter_kwargs: passed to the label env's adapter (e.g. a fixed start)
    :param seed: seeds the GAN, the buffers and the goal sampling
    :param verbose: 1 prints one line per outer iteration
    """

    def __init__(
        self,
        method: PartSpec = "goalgan",
        labeler: PartSpec | None = None,
        guards: Sequence[PartSpec] | None = None,
        preset: str = AUTO,
        n_goals: int | None = None,
        steps_per_iteration: int | None = None,
        goid_range: tuple[float, float] = (0.1, 0.9),
        gan_kwargs: dict[str, Any] | None = None,
        label_env: gym.Env | str | None = None,
        adapter_kwargs: dict[str, Any] | None = None,
        seed: int | None = None,
        verbose: int = 0,
    ):
        super().__init__(verbose)
        # Every argument is checked here, before any training step: the parts' specs are built once now (unknown
        # names and keyword arguments, bad values), and again from the preset when the callback is attached.
        method_name, _ = parse_spec(make_sampler(method), "method")
        if labeler is not None:
            make_labeler(labeler)
        if guards is not None:
            make_guards(list(guards) if isinstance(guards, tuple) else guards)
        self.preset = check_preset(preset)
        for name, value in (("n_goals", n_goals), ("steps_per_iteration", steps_per_iteration)):
            if value is not None and (not isinstance(value, (int, np.integer)) or isinstance(value, bool)
                                      or value < 1):
                raise ValueError(f"GoalGANCallback: {name} must be an integer >= 1, got {value!r}")
        try:
            r_min, r_max = (float(v) for v in goid_range)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"GoalGANCallback: goid_range must be (R_min, R_max), got {goid_range!r}") from exc
        check_success_bounds(r_min, r_max)
        self._explicit: dict[str, Any] = dict(method=method, labeler=labeler, guards=None if guards is None else
                                              list(guards), n_goals=n_goals, steps_per_iteration=steps_per_iteration,
                                              gan_kwargs=check_gan_kwargs(gan_kwargs) if gan_kwargs is not None
                                              else None)
        self.method = method_name
        self.r_min, self.r_max = r_min, r_max
        self.adapter_kwargs = adapter_kwargs or {}
        self._label_env_arg = label_env
        if label_env is not None and not isinstance(label_env, (gym.Env, str)):
            raise TypeError(f"GoalGANCallback: label_env must be a gym env, an env id or None, got {label_env!r}")
        if adapter_kwargs is not None and not isinstance(adapter_kwargs, dict):
            raise TypeError(f"GoalGANCallback: adapter_kwargs must be a dict or None, got {adapter_kwargs!r}")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
            raise ValueError(f"GoalGANCallback: seed must be an integer >= 0 or None, got {seed!r}")

        self.context = CurriculumContext(rng=np.random.default_rng(seed), seed=seed, n_goals=0, r_min=r_min,
                                         r_max=r_max, gan_kwargs={}, verbose=verbose, record=self._record,
                                         rollout_success=self._rollout_success, achieved_goals=self._achieved_goals,
                                         goal_values=self.goal_values, demo_goals=self._demo_goals,
                                         check_gan_losses=self._check_gan_losses)
        #: The preset the settings came from (the learner family's once attached, with ``preset="auto"``).
        self.preset_name: str | None = None if self.preset == AUTO else self.preset
        self._configure(self.preset_name)

        self.label_env: GoalCurriculumWrapper | None = None
        self.goals: np.ndarray | None = None
        self.curriculum_env_steps = 0  # labelling, initialisation and oracle rollouts
        self.curriculum_seconds = 0.0  # wall time spent in labelling and GAN training
        #: One entry per outer iteration: total env steps and the shares of GOID / too easy / too hard goals.
        self.label_history: list[dict[str, float]] = []
        self._last_iteration_step = 0
        self._pending_state: dict[str, Any] | None = None
        self._pending_path = ""
        # Episode outcomes taken from the envs by state_dict() before the outer iteration that labels them.
        self._carried_records: list[dict[str, np.ndarray]] = []
        self.last_labels: np.ndarray | None = None  # difficulty labels of the last labelled set (for plots)
        self.last_labelled_goals: np.ndarray | None = None
        #: Non-finite goals (a diverged GAN's NaN) replaced before reaching the envs, over the whole run.
        self.n_nonfinite_goals = 0
        self._warned: set[str] = set()  # which of the once-per-run warnings were given
        # Observers of the outer iterations (add_iteration_listener); not part of state_dict().
        self._iteration_listeners: list[IterationListener] = []

    # -- configuration -----------------------------------------------------------------------------------------
    def _configure(self, preset: str | None) -> None:
        """Build the parts from ``preset``'s settings (None: the classes' defaults) with the explicit arguments on
        top, and put them into the context."""
        explicit = self._explicit
        if preset is None:
            base: dict[str, Any] = {"n_goals": None, "steps_per_iteration": None, "method": self.method,
                                    "labeler": "episodes", "guards": [], "gan_kwargs": {}}
        else:
            base = preset_settings(preset, self.method)
        method = merge_spec(base["method"], explicit["method"], "method")
        labeler = merge_spec(base["labeler"], explicit["labeler"], "labeler")
        guards = base["guards"] if explicit["guards"] is None else explicit["guards"]
        gan_kwargs = {**base["gan_kwargs"], **(explicit["gan_kwargs"] or {})}
        self.n_goals: int | None = explicit["n_goals"] or base["n_goals"]
        self.steps_per_iteration: int | None = explicit["steps_per_iteration"] or base["steps_per_iteration"]
        self.sampler: GoalSampler = make_sampler(method)
        self.labeler: Labeler = make_labeler(labeler)
        self.guards: list[Guard] = make_guards(list(guards))
        self.gan_kwargs = check_gan_kwargs(gan_kwargs)
        if self.n_goals is not None:
            self.sampler.check(self.n_goals)
        ctx = self.context
        ctx.n_goals = self.n_goals or 0
        ctx.gan_kwargs = self.gan_kwargs
        ctx.sampler, ctx.labeler = self.sampler, self.labeler
        for part in (self.sampler, self.labeler, *self.guards):
            part.attach(ctx)

    @property
    def settings(self) -> dict[str, Any]:
        """The resolved settings: ``preset``, ``n_goals``, ``steps_per_iteration``, ``method``, ``labeler``,
        ``guards`` (specs as dicts) and ``gan_kwargs``, as logged and saved."""
        return {"preset": self.preset_name, "n_goals": self.n_goals, "steps_per_iteration": self.steps_per_iteration,
                "method": self.sampler.config(), "labeler": self.labeler.config(),
                "guards": [g.config() for g in self.guards], "gan_kwargs": dict(self.gan_kwargs),
                "goid_range": [self.r_min, self.r_max]}

    def guard(self, name: str) -> Guard | None:
        """The guard named ``name`` in use, or None."""
        return next((g for g in self.guards if g.name == name), None)

    # The shared pieces live in the context (the parts read them there); the callback's names for them.
    @property
    def rng(self) -> np.random.Generator:
        return self.context.rng

    @rng.setter
    def rng(self, value: np.random.Generator) -> None:
        self.context.rng = value

    @property
    def seed(self) -> int | None:
        return self.context.seed

    @seed.setter
    def seed(self, value: int | None) -> None:
        self.context.seed = value

    @property
    def iteration(self) -> int:
        return self.context.iteration

    @iteration.setter
    def iteration(self, value: int) -> None:
        self.context.iteration = int(value)

    @property
    def gan(self) -> GoalGAN | None:
        return self.context.gan

    @property
    def buffer(self) -> GoalBuffer | None:
        return self.context.buffer

    @property
    def adapter(self) -> Any:
        return self.context.adapter

    @property
    def success_model(self) -> KernelSuccessModel | None:
        return self.labeler.success_model

    def _record(self, key: str, value: Any) -> None:
        self.logger.record(key, value)

    # -- observers --------------------------------------------------------------------------------------------
    def add_iteration_listener(self, listener: IterationListener) -> IterationListener:
        """Call ``listener(self, goid_fraction)`` after every outer iteration.

        It is called once the iteration's goals are labelled and the next set is pushed, before the iteration's
        values are logged: :attr:`iteration` is already the new count, :attr:`last_labelled_goals` /
        :attr:`last_labels` are the goals just labelled (and their too hard / GOID / too easy labels),
        :attr:`goals` the set just pushed and ``goid_fraction`` the GOID share of the labelled goals. This is how
        pictures and other observers attach without the curriculum knowing about them (e.g.
        :class:`sb3_goalgan.plotting.GoalSpacePlotCallback`). A listener should only read: what it changes in the
        callback changes the curriculum.

        Listeners are not part of :meth:`state_dict` (a loaded curriculum has the listeners of the callback it is
        loaded into). Adding one twice registers it once.

        :param listener: called as ``listener(callback, goid_fraction)``
        :return: ``listener`` (so that the method can be used as a decorator)
        """
        if not callable(listener):
            raise TypeError(f"add_iteration_listener: {listener!r} is not callable")
        if listener not in self._iteration_listeners:
            self._iteration_listeners.append(listener)
        return listener

    def remove_iteration_listener(self, listener: IterationListener) -> None:
        """Stop calling ``listener`` (nothing happens if it was not registered)."""
        if listener in self._iteration_listeners:
            self._iteration_listeners.remove(listener)

    @property
    def iteration_listeners(self) -> tuple[IterationListener, ...]:
        """The registered outer-iteration listeners, in calling order."""
        return tuple(self._iteration_listeners)

    # -- set-up -----------------------------------------------------------------------------------------------
    def _make_label_env(self) -> GoalCurriculumWrapper:
        env = self._label_env_arg
        if env is None:
            spec = self.training_env.get_attr("spec", indices=[0])[0]
            if spec is None:
                raise ValueError("the training env has no spec: pass label_env to GoalGANCallback")
            env = make_registered_env(spec)
        elif isinstance(env, str):
            env = gym.make(env)
        if not isinstance(env, GoalCurriculumWrapper):
            env = GoalCurriculumWrapper(env, adapter_kwargs=self.adapter_kwargs)
        return env

    def _init_callback(self) -> None:
        # Every copy, not only env 0: goals are pushed to (and outcomes read from) all of them with env_method.
        wrapped = self.training_env.env_is_wrapped(GoalCurriculumWrapper)
        missing = [i for i, ok in enumerate(wrapped) if not ok]
        if missing:
            raise ValueError(
                f"GoalGANCallback needs every training env wrapped in GoalCurriculumWrapper "
                f"(e.g. make_vec_env(..., wrapper_class=GoalCurriculumWrapper)): training env indices {missing} "
                f"of {len(wrapped)} are not"
            )
        # Each copy names its index in its errors (a non-finite observation or reward: which env, which step).
        for index in range(len(wrapped)):
            self.training_env.env_method("set_env_index", index, indices=[index])
        ctx = self.context
        # learn() may be called several times (chunked training, resumed runs): set up once.
        first = self.label_env is None
        if first:
            if self.preset == AUTO:
                self.preset_name = learner_family(self.model)
                self._configure(self.preset_name)
            if self._pending_state is not None:
                self._check_compatible(self._pending_state, self._pending_path)
            self.label_env = self._make_label_env()
            if self.seed is not None:
                self.label_env.reset(seed=self.seed)
            if self.verbose or self.preset == AUTO:
                line = f"[GoalGAN] {self.method}, preset {self.preset_name}: {format_settings(self.settings)}"
                if self.verbose:
                    print(line)
                self.logger.log(line)
        ctx.model = self.model
        ctx.rng = self.rng
        adapter = ctx.adapter = self.label_env.adapter
        assert self.n_goals is not None
        if ctx.buffer is None:
            ctx.buffer = GoalBuffer(adapter.goal_dim, coll_eps=self.sampler.coll_eps, seed=self.seed)
        self.labeler.setup(active=self.sampler.uses_labels)
        self.sampler.setup()
        for guard in self.guards:
            guard.setup()
        if self._pending_state is not None:
            self._apply_state(self._pending_state, self._pending_path)
            self._pending_state = None
        if self.sampler.reward_type is not None:
            # The baseline's reward (uniform_l2); other methods keep the reward the wrappers were built with.
            self.training_env.env_method("set_reward_type", self.sampler.reward_type)

    def _on_training_start(self) -> None:
        # The outer-iteration clock runs on across learn() calls (chunked training, reset_num_timesteps=False);
        # it restarts only with the first call or when SB3 restarts num_timesteps.
        if self.goals is None or self.num_timesteps < self._last_iteration_step:
            self._last_iteration_step = self.num_timesteps
        if self.goals is None:
            start = time.perf_counter()
            self.sampler.initialise()
            self.goals = self._next_goals()
            self.curriculum_seconds += time.perf_counter() - start
        self._push_goals()

    # -- the outer iteration ----------------------------------------------------------------------------------
    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        # At a rollout's end the learner is between collection and update: a safe point for new goals.
        assert self.steps_per_iteration is not None
        if self.num_timesteps - self._last_iteration_step >= self.steps_per_iteration:
            self._last_iteration_step = self.num_timesteps
            self.outer_iteration()

    def _active_guards(self) -> list[Guard]:
        """The guards that act with this method (stall and frontier only with the GAN-based ones; none with a method
        that sets no goals)."""
        if not self.sampler.sets_goals:
            return []
        return [g for g in self.guards if self.sampler.follows_frontier or not g.frontier_only]

    def outer_iteration(self) -> None:
        """Label the current goals, let the method learn from them, sample and push the next goal set."""
        assert self.goals is not None and self.buffer is not None
        start = time.perf_counter()
        records = self._carried_records + self.training_env.env_method("pop_episode_records")
        self._carried_records = []
        success = self.labeler.estimate(self.goals, records)
        attempted = ~np.isnan(success)
        goals, success = self.goals[attempted], success[attempted]
        self.last_labelled_goals = goals
        self.last_labels = difficulty_labels(success, self.r_min, self.r_max) if len(goals) else np.zeros(0, int)
        labels = (self.last_labels == GOID).astype(np.float32)  # the GAN's binary labels (goid_labels)
        goid_fraction = float(labels.mean()) if len(labels) else 0.0

        losses = self.sampler.update(goals, self.last_labels)
        guards = self._active_guards()
        for guard in guards:
            guard.observe(goals, self.last_labels, goid_fraction)
        plan = GoalPlan(self.n_goals or 0)
        for guard in guards:
            guard.plan(plan)
        self.goals = self._next_goals(plan)
        self._push_goals()
        self.iteration += 1
        self.curriculum_seconds += time.perf_counter() - start
        for listener in list(self._iteration_listeners):
            listener(self, goid_fraction)

        self.logger.record("curriculum/iteration", self.iteration)
        self.logger.record("curriculum/goid_fraction", goid_fraction)
        # The other two classes of the paper's goal-label plots: which way a collapsing GOID share went.
        too_easy = float(np.mean(self.last_labels == TOO_EASY)) if len(goals) else 0.0
        too_hard = float(np.mean(self.last_labels == TOO_HARD)) if len(goals) else 0.0
        self.logger.record("curriculum/too_easy_fraction", too_easy)
        self.logger.record("curriculum/too_hard_fraction", too_hard)
        self.logger.record("curriculum/attempted_fraction", len(goals) / max(len(attempted), 1))
        entry = dict(env_steps=self.total_env_steps, goid=goid_fraction, too_easy=too_easy, too_hard=too_hard,
                     n_labelled=len(labels))
        guard_stats: dict[str, float] = {}
        for guard in guards:
            guard_stats.update(guard.stats)
        labeler_stats = self.labeler.stats
        if (self.labeler.detailed_history and self.sampler.uses_labels) or guards:
            # Model labels and guards only, so that the other runs keep the summaries they had.
            entry.update({k: v for k, v in labeler_stats.items() if np.isfinite(v)})
            entry.update(guard_stats)
        self.label_history.append(entry)
        for key, value in {**labeler_stats, **guard_stats}.items():
            self.logger.record(f"curriculum/{key}", value)
        self.logger.record("curriculum/n_goals", len(self.goals))
        self.logger.record("curriculum/n_labelled", len(labels))
        self.logger.record("curriculum/buffer_size", len(self.buffer))
        self.logger.record("curriculum/gan_d_loss", losses["d_loss"])
        self.logger.record("curriculum/gan_g_loss", losses["g_loss"])
        self.logger.record("curriculum/label_env_steps", self.curriculum_env_steps)
        self.logger.record("curriculum/total_env_steps", self.total_env_steps)
        self.logger.record("curriculum/overhead_seconds", self.curriculum_seconds)
        if self.verbose:
            print(
                f"[GoalGAN] it {self.iteration} steps {self.total_env_steps} goid {goid_fraction:.2f} "
                f"easy {too_easy:.2f} hard {too_hard:.2f} buffer {len(self.buffer)} d_loss {losses['d_loss']:.3f}"
            )

    @property
    def total_env_steps(self) -> int:
        """Learner env steps plus the curriculum's own rollouts: the budget the paper's curves count."""
        return int(self.num_timesteps + self.curriculum_env_steps)

    def _next_goals(self, plan: GoalPlan | None = None) -> np.ndarray:
        """The next goal set as ``plan`` says (no plan: the method's goals alone): the method's goals, or a guard's
        instead (a stalled set), then the guards' shares of the main set (the frontier), then their tail (old
        goals replayed)."""
        plan = plan or GoalPlan(self.n_goals or 0)
        if plan.takeover is not None:
            main = plan.takeover.propose(plan.n_main)
        else:
            n_shared = sum(k for _, k in plan.shares)
            parts = [self.sampler.sample(plan.n_main - n_shared)] + [g.propose(k) for g, k in plan.shares]
            main = parts[0] if len(parts) == 1 else np.concatenate(parts)
        tail = [g.propose(k) for g, k in plan.tail]
        if not tail:
            return main
        return np.concatenate([main, *tail]).astype(np.float32)

    # -- pieces ------------------------------------------------------------------------------------------------
    def _rollout_success(self, goals: np.ndarray, n_rollouts: int, deterministic: bool) -> np.ndarray:
        """Success rate per goal over ``n_rollouts`` rollouts each in the label env (env steps counted)."""
        assert self.label_env is not None
        # The wrapper's own goal bookkeeping (and terminate-on-success) must not interfere: roll out the inner env.
        result = evaluate_coverage(
            self.model,
            self.label_env.env,
            goals=goals,
            n_rollouts=n_rollouts,
            deterministic=deterministic,
            seed=int(self.rng.integers(2**31)),
            require_feasible=False,  # a curriculum's goals may all be infeasible (early, or the uniform baseline)
        )
        self.curriculum_env_steps += int(result.env_steps)
        return np.asarray(result.per_goal, dtype=np.float64)

    def _achieved_goals(self, n_episodes: int) -> np.ndarray:
        """Every achieved goal along ``n_episodes`` rollouts of the current policy towards the env's goals."""
        assert self.label_env is not None
        env = self.label_env
        env.set_goals(None)
        achieved = []
        for _ in range(n_episodes):
            obs, _ = env.reset(seed=int(self.rng.integers(2**31)))
            done = False
            while not done:
                achieved.append(np.array(obs["achieved_goal"], dtype=np.float32))
                action = predict_actions(self.model, obs, deterministic=False)
                obs, _, terminated, truncated, _ = env.step(action)
                self.curriculum_env_steps += 1
                done = terminated or truncated
            achieved.append(np.array(obs["achieved_goal"], dtype=np.float32))
        env.pop_episode_records()
        return np.stack(achieved)

    def _demo_goals(self) -> np.ndarray | None:
        """The final achieved goal of each demonstration episode of the learner (``model.demonstrations``, a
        goalGAIL learner's :class:`~sb3_goalgan.demos.Demonstrations`), or None without demonstrations."""
        demonstrations = getattr(self.model, "demonstrations", None)
        return None if demonstrations is None else demonstrations.final_achieved_goals()

    def goal_values(self, goals: np.ndarray) -> np.ndarray | None:
        """The learner's critic value of pursuing each goal from a start state of the label env (a reset, no env
        step): :func:`~sb3_goalgan.goalgan.critic_labels.start_state_values`; None for a learner without a critic."""
        assert self.label_env is not None
        if not has_critic(self.model):
            return None
        return start_state_values(self.model, self.label_env.env, goals, seed=int(self.rng.integers(2**31)))

    def _push_goals(self) -> None:
        assert self.goals is not None
        self.goals = self._finite_goals(self.goals)
        self._log_infeasible(self.goals)
        # A method that sets no goals (env_goals) leaves every episode the env's own goal: the wrapper's pass-through.
        self.training_env.env_method("set_goals", self.goals if self.sampler.sets_goals else None)

    def _log_infeasible(self, goals: np.ndarray) -> None:
        """Log ``curriculum/infeasible_fraction``: the share of the pushed goals outside the feasible set (inside a
        maze's walls, off the point mass's slab), where the goal adapter can tell."""
        try:
            feasible = np.asarray(self.adapter.is_feasible(goals), dtype=bool)
        except NotImplementedError:
            return
        self.logger.record("curriculum/infeasible_fraction", float(1.0 - feasible.mean()) if len(goals) else 0.0)

    def _warn_once(self, key: str, message: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            warnings.warn(message, RuntimeWarning, stacklevel=3)
        if self.verbose:
            print(f"[GoalGAN] {message}")

    def _finite_goals(self, goals: np.ndarray) -> np.ndarray:
        """``goals`` with every non-finite goal replaced, logged as ``curriculum/nonfinite_goals``.

        A diverged GAN samples NaN goals; pushed to the envs they reach the policy's observations and crash the
        learner inside torch. They are replaced by goals from the goal buffer (GOID goals found so far) or, while
        it is empty, by uniform goals in the goal box, and the run goes on; a warning is given once per run.
        """
        goals = check_goals(goals, self.adapter.goal_dim, name="goals", owner="GoalGANCallback", finite=False).copy()
        bad = ~np.isfinite(goals).all(axis=1)
        n_bad = int(bad.sum())
        self.logger.record("curriculum/nonfinite_goals", n_bad)
        if n_bad == 0:
            return goals
        assert self.buffer is not None
        source = "goal buffer" if len(self.buffer) else "uniform goals in the goal box"
        goals[bad] = self.buffer.sample(n_bad) if len(self.buffer) else self.adapter.sample_uniform(self.rng, n_bad)
        self.n_nonfinite_goals += n_bad
        self._warn_once(
            "nonfinite_goals",
            f"GoalGANCallback: {n_bad} of {len(goals)} goals of iteration {self.iteration} are not finite (NaN / inf: "
            f"has the GAN diverged?); replaced by goals from the {source} (logged as curriculum/nonfinite_goals, "
            "warned once)",
        )
        return goals

    def _check_gan_losses(self, losses: dict[str, float], stage: str) -> None:
        """Say so (warn once, log ``curriculum/gan_nonfinite_loss``) when the GAN's losses are NaN / inf."""
        finite = bool(np.isfinite([losses["d_loss"], losses["g_loss"]]).all())
        self.logger.record("curriculum/gan_nonfinite_loss", int(not finite))
        if not finite:
            self._warn_once(
                "nonfinite_loss",
                f"GoalGANCallback: the GAN's losses are not finite at {stage} (d_loss={losses['d_loss']}, "
                f"g_loss={losses['g_loss']}): the GAN has diverged and its goals are no longer a curriculum; "
                "non-finite goals are replaced (curriculum/nonfinite_goals). Try a lower gan_kwargs['lr'].",
            )

    # -- persistence --------------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Everything a resumed run needs to continue the same curriculum, as tensors and plain containers (what
        ``torch.load(weights_only=True)`` reads without running code).

        That includes the outer-iteration clock and, during training, the outcomes of the episodes finished since
        the last outer iteration (read from the envs, which keep them until that iteration labels them), so that a
        run resumed from a checkpoint saved mid-iteration labels its goals from the same episodes. Reading changes
        nothing: saving twice, or saving and going on, labels each episode once. The resolved settings and the goal
        dimension are saved too, so that :meth:`load` can say what does not fit.
        """
        records = list(self._carried_records)
        if getattr(self, "model", None) is not None and self.model.get_env() is not None and self.goals is not None:
            records += self.training_env.env_method("episode_records")
        adapter = self.context.adapter
        return _to_saved({
            "method": self.method,
            "preset": self.preset_name,
            "settings": self.settings,
            "goal_dim": None if adapter is None else adapter.goal_dim,
            "gan": None if self.gan is None else self.gan.state_dict(),
            "buffer": None if self.buffer is None else self.buffer.state_dict(),
            "goals": self.goals,
            "rng": self.rng.bit_generator.state,
            "iteration": self.iteration,
            "curriculum_env_steps": self.curriculum_env_steps,
            "curriculum_seconds": self.curriculum_seconds,
            "label_history": list(self.label_history),
            "last_iteration_step": self._last_iteration_step,
            "episode_records": records,
            "sampler": self.sampler.state_dict(),
            "labeler": self.labeler.state_dict(),
            "guards": {g.name: g.state_dict() for g in self.guards},
        })

    def _check_compatible(self, state: dict[str, Any], source: str = "saved curriculum") -> None:
        """Raise ``ValueError`` naming what a saved curriculum has that this callback does not: the method, the
        preset, the goal dimension, the GAN's shape."""
        problems = []
        if state.get("method") != self.method:
            problems.append(f"method {state.get('method')!r} (this callback: {self.method!r})")
        saved_preset = state.get("preset")
        if self.preset_name is not None and saved_preset is not None and saved_preset != self.preset_name:
            problems.append(f"preset {saved_preset!r} (this callback: {self.preset_name!r})")
        adapter = self.context.adapter
        if adapter is not None and state.get("goal_dim") is not None and int(state["goal_dim"]) != adapter.goal_dim:
            problems.append(f"goal dimension {state['goal_dim']} (this env: {adapter.goal_dim})")
        saved_gan = (state.get("settings") or {}).get("gan_kwargs") or {}
        gan_defaults = {p.name: p.default for p in inspect.signature(GoalGAN).parameters.values()}
        for key in _GAN_SHAPE:
            saved = saved_gan.get(key, gan_defaults[key])
            mine = self.gan_kwargs.get(key, gan_defaults[key])
            if (list(saved) if isinstance(saved, (list, tuple)) else saved) != (
                    list(mine) if isinstance(mine, (list, tuple)) else mine):
                problems.append(f"GAN {key} {saved!r} (this callback's gan_kwargs: {mine!r})")
        if self.gan is not None and state.get("gan") is not None:
            for net in ("generator", "discriminator"):
                ours = getattr(self.gan, net).state_dict()
                for key, tensor in state["gan"][net].items():
                    if key not in ours or tuple(ours[key].shape) != tuple(tensor.shape):
                        problems.append(f"GAN {net} {key} of shape {tuple(tensor.shape)} (this GAN: "
                                        f"{None if key not in ours else tuple(ours[key].shape)})")
                        break
        if problems:
            raise ValueError(f"{source}: the saved curriculum does not fit this GoalGANCallback: saved with "
                             + "; ".join(problems))

    def _apply_state(self, state: dict[str, Any], source: str = "saved curriculum") -> None:
        self._check_compatible(state, source)
        if state["gan"] is not None:
            assert self.gan is not None
            self.gan.load_state_dict(state["gan"])
        state = _legacy_parts(_from_saved({k: v for k, v in state.items() if k != "gan"}))
        if state["buffer"] is not None:
            assert self.buffer is not None
            self.buffer.load_state_dict(state["buffer"])
        self.goals = None if state["goals"] is None else np.asarray(state["goals"], dtype=np.float32)
        self.rng.bit_generator.state = state["rng"]
        self.iteration = state["iteration"]
        self.curriculum_env_steps = int(state["curriculum_env_steps"])
        self.curriculum_seconds = float(state["curriculum_seconds"])
        self.label_history = list(state.get("label_history", []))
        self._last_iteration_step = int(state.get("last_iteration_step", 0))
        self._carried_records = list(state.get("episode_records", []))
        self.sampler.load_state_dict(state.get("sampler", {}))
        self.labeler.load_state_dict(state.get("labeler", {}))
        saved_guards = state.get("guards", {})
        for guard in self.guards:
            guard.load_state_dict(saved_guards.get(guard.name, {}))

    def save(self, path: str | os.PathLike) -> None:
        """Save the curriculum (GAN, optimisers, goal buffer, RNG, parts' state, settings) to ``path``; it loads
        with ``torch.load(weights_only=True)``."""
        th.save(self.state_dict(), path)

    def load(self, path: str | os.PathLike) -> None:
        """Load a curriculum saved by :meth:`save`; applied now if the callback is set up, else when training starts.

        The file is read with ``torch.load(weights_only=True)`` (tensors and plain containers, and the plain numpy
        arrays of files of the earlier layout: no code runs) and checked against this callback (method, preset, goal
        dimension, GAN shape).

        :raises ValueError: a file that is not such a curriculum, or one that does not fit (naming the file and what
            differs)
        """
        source = os.fspath(path)
        state = read_curriculum_file(source)
        self._check_compatible(state, source)
        if self.label_env is None:  # not set up yet (_init_callback builds the parts' state)
            self._pending_state, self._pending_path = state, source
            if self.preset == AUTO and self.preset_name is None and state.get("preset") is not None:
                # Until it is attached, a callback that chooses its preset from the learner reports the settings
                # it was saved with (a job resumed at its budget trains no more, so it is never attached); attaching
                # chooses again and refuses a learner of another family (_check_compatible).
                self.preset_name = state["preset"]
                self._configure(self.preset_name)
        else:
            self._apply_state(state, source)
