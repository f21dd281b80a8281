"""Goals that stay GOID but stop spreading are pushed outward; noisy goals can be reflected into the box instead of
being clipped onto its faces."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from sb3_contrib import TRPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

import sb3_goalgan.envs  # noqa: F401
from sb3_goalgan.goalgan import GoalCurriculumWrapper, GoalGANCallback
from sb3_goalgan.goalgan.frontier import into_box, lattice_cells, outermost, touched_cells

th.set_num_threads(1)
PM2 = "sb3_goalgan/PointMass2D-v0"  # goal box [-5, 5]^2


def test_reflect_mirrors_goals_back_inside_and_clip_piles_them_on_the_faces():
    low, high = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    goals = np.array([[1.2, 0.0], [-1.5, 0.3], [3.5, -1.0], [0.4, -0.2]])
    np.testing.assert_allclose(into_box(goals, low, high, "reflect"), [[0.8, 0.0], [-0.5, 0.3], [-0.5, -1.0],
                                                                       [0.4, -0.2]], atol=1e-6)
    np.testing.assert_array_equal(into_box(goals, low, high, "clip"), np.clip(goals, low, high).astype(np.float32))
    noisy = np.random.default_rng(0).normal(0.8, 0.5, size=(1000, 2))  # a cluster near the x = 1 face
    on_face = {m: np.mean(np.isclose(np.abs(into_box(noisy, low, high, m)), 1.0).any(axis=1)) for m in ("clip",
                                                                                                         "reflect")}
    assert on_face["clip"] > 0.3 and on_face["reflect"] == 0.0
    with pytest.raises(ValueError, match="out_of_bounds"):
        into_box(goals, low, high, "wrap")


def test_lattice_reach_and_sparse_rim():
    low, high = np.array([-5.0, -5.0]), np.array([5.0, 5.0])
    np.testing.assert_array_equal(lattice_cells(np.array([[-5.0, 4.99], [0.0, 5.0]]), low, high, 10), [[0, 9], [5, 9]])
    assert touched_cells(np.zeros((0, 2)), low, high, 10) == 0
    cluster = np.random.default_rng(0).normal(0.0, 0.1, size=(40, 2))
    strays = np.array([[4.0, 4.0], [-4.0, 3.0], [0.0, -4.5]])
    goals = np.concatenate([cluster, strays])
    assert touched_cells(goals, low, high, 10) == touched_cells(cluster, low, high, 10) + 3
    rim = outermost(goals, low, high, k=5, share=3 / len(goals))
    assert sorted(map(tuple, rim.round(3))) == sorted(map(tuple, strays.astype(np.float32).round(3)))


def _confined_curriculum(tmp_path, frontier: dict | None = None, **method_kwargs) -> GoalGANCallback:
    """A curriculum whose GAN only ever generates goals in the left part of the box (x in [-4, -1]) and never
    learns, all of them GOID: it never proposes the right half on its own."""
    env = make_vec_env(PM2, n_envs=1, seed=0, wrapper_class=GoalCurriculumWrapper)
    model = TRPO("MultiInputPolicy", env, n_steps=64, batch_size=64, policy_kwargs=dict(net_arch=[8]), seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    guards = [] if frontier is None else [{"name": "frontier", **frontier}]
    cb = GoalGANCallback(method=dict(name="goalgan", goal_noise_std=0.0, **method_kwargs), labeler="predictor",
                         guards=guards, n_goals=60, steps_per_iteration=10**9, seed=0, preset="paper")
    cb.init_callback(model)
    rng = np.random.default_rng(0)
    cb.gan.sample = lambda n: np.stack([rng.uniform(-4, -1, n), rng.uniform(-4, 4, n)], axis=1).astype(np.float32)
    cb.gan.train = lambda *args, **kw: {"d_loss": 0.0, "g_loss": 0.0}
    cb.goals = cb._next_goals()
    return cb


def _iterate(cb: GoalGANCallback, n: int) -> list[float]:
    """``n`` outer iterations; every goal is attempted once and half of them succeed, finely interleaved over the
    whole box (success rate 1/2 everywhere: all GOID). Returns the largest x of each new set."""
    right = []
    for _ in range(n):
        success = np.floor(cb.goals * 4).astype(int).sum(axis=1) % 2 == 0
        cb._carried_records = [dict(goal_id=np.arange(len(cb.goals)), goal=cb.goals, success=success)]
        cb.outer_iteration()
        right.append(float(cb.goals[:, 0].max()))
    return right


def test_goals_that_stay_goid_but_stop_spreading_reach_the_other_half(tmp_path):
    confined = _confined_curriculum(tmp_path / "confined")
    assert max(_iterate(confined, 10)) <= -1.0  # all GOID, so the stall rule would never fire; the right half: never
    assert all(h["goid"] > 0.8 for h in confined.label_history)

    cb = _confined_curriculum(tmp_path / "push", frontier=dict(patience=2))
    right = _iterate(cb, 10)  # the stub GAN never follows: each push waits for the reach to stall again
    pushed = [h["frontier_action"] for h in cb.label_history]
    # The left part's 24 lattice cells are all reached after 3 iterations; 2 more without a new cell, then a push
    # of a share frontier_fraction = 1/2 of the 60 goals.
    assert pushed[:4] == [0, 0, 0, 0] and pushed[4] == 30
    assert max(right) > 0.0
    # Tried and GOID, the pushed goals join the buffer: the curriculum's reach now spans the right half too.
    assert (cb.buffer.goals[:, 0] > 0.0).sum() >= 5
    box = cb.adapter.goal_low, cb.adapter.goal_high
    assert touched_cells(cb.buffer.goals, *box, 10) > touched_cells(confined.buffer.goals, *box, 10) + 10
    assert {"frontier_action", "frontier_count", "frontier_reach", "frontier_novel_fraction",
            "frontier_model_goid_fraction"} <= set().union(*cb.label_history)
    assert "curriculum/frontier_action" in cb.logger.name_to_value


def test_no_push_once_every_lattice_cell_is_reached(tmp_path):
    cb = _confined_curriculum(tmp_path, frontier=dict(patience=1, grid=1))  # one cell: reached at once
    _iterate(cb, 4)
    assert [h["frontier_action"] for h in cb.label_history] == [0, 0, 0, 0]
    assert cb.guard("frontier").count >= 1 and cb.guard("frontier").reach == 1


def test_a_push_that_reaches_nothing_new_gives_up(tmp_path):
    """A push whose goals land where the buffer already reaches (here: stubbed to the GAN's own left part) never
    grows the reach: without give_up it fires at every iteration to the end; with it, it stops after 3."""
    def confined_push(**kwargs):
        cb = _confined_curriculum(tmp_path / str(kwargs), frontier=dict(patience=2, **kwargs))
        cb.guard("frontier").propose = cb.gan.sample
        return cb

    def pushed(cb):
        return [h["frontier_action"] > 0 for h in cb.label_history]

    forever = confined_push()
    _iterate(forever, 12)
    assert pushed(forever) == [False] * 4 + [True] * 8  # from the 5th iteration (see above), then at every one
    cb = confined_push(give_up=3)
    _iterate(cb, 12)
    assert pushed(cb) == [False] * 4 + [True] * 3 + [False] * 5
    assert cb.guard("frontier").pushes == 3 and cb.label_history[-1]["frontier_pushes"] == 3
    # The reach growing again re-arms the push (here: the buffer gains a goal in a new cell).
    cb.buffer.add(np.array([[4.5, 4.5]], dtype=np.float32))
    _iterate(cb, 3)
    assert pushed(cb)[-3:] == [False, False, True] and cb.guard("frontier").pushes == 1
    with pytest.raises(ValueError, match="give_up"):
        GoalGANCallback(guards=[{"name": "frontier", "give_up": -1}])


def test_frontier_state_survives_save_load_and_bad_kwargs_are_named(tmp_path):
    cb = _confined_curriculum(tmp_path, frontier=dict(patience=2), out_of_bounds="reflect")
    _iterate(cb, 4)
    cb.save(tmp_path / "curriculum.pt")
    resumed = GoalGANCallback(labeler="predictor", guards=[{"name": "frontier", "patience": 2}], n_goals=60, seed=5,
                              preset="paper")
    resumed.load(tmp_path / "curriculum.pt")
    env = make_vec_env(PM2, n_envs=1, wrapper_class=GoalCurriculumWrapper)
    resumed.init_callback(TRPO("MultiInputPolicy", env, n_steps=64, batch_size=64, policy_kwargs=dict(net_arch=[8])))
    assert resumed.guard("frontier").state_dict() == cb.guard("frontier").state_dict()
    assert cb.guard("frontier").reach > 0
    for bad in (dict(patience=-1), dict(fraction=0.0), dict(grid=0)):
        with pytest.raises(ValueError, match=next(iter(bad))):
            GoalGANCallback(guards=[{"name": "frontier", **bad}])
    with pytest.raises(ValueError, match="unknown argument 'patiense'.*'patience'"):
        GoalGANCallback(guards=[{"name": "frontier", "patiense": 2}])
    with pytest.raises(ValueError, match="out_of_bounds"):
        GoalGANCallback(method=dict(name="goalgan", out_of_bounds="wrap"), preset="paper")


@pytest.mark.parametrize("out_of_bounds", ["clip", "reflect"])
def test_generated_goals_on_the_box_faces(tmp_path, out_of_bounds):
    """With wide noise around goals near the box's corner, clipping puts a large share of the GAN's goals on the
    box's faces; reflecting puts none there."""
    cb = _confined_curriculum(tmp_path, out_of_bounds=out_of_bounds, buffer_fraction=0.0)
    cb.sampler.goal_noise_std = 0.3
    goals = cb.sampler.sample(400)
    assert ((goals >= -5.0) & (goals <= 5.0)).all()
    on_face = float(np.isclose(np.abs(goals), 5.0).any(axis=1).mean())
    assert on_face > 0.1 if out_of_bounds == "clip" else on_face == 0.0


def test_frontier_push_and_reflection_train_end_to_end():
    env = make_vec_env(PM2, n_envs=2, seed=0, wrapper_class=GoalCurriculumWrapper)
    model = TRPO("MultiInputPolicy", env, n_steps=128, batch_size=128, policy_kwargs=dict(net_arch=[16]), seed=0)
    cb = GoalGANCallback(method=dict(name="goalgan", out_of_bounds="reflect", gan_iterations=5, init_gan_iterations=5,
                                     init_episodes=1),
                         labeler="predictor", guards=[{"name": "frontier", "patience": 1}], n_goals=10,
                         steps_per_iteration=128, seed=0, preset="paper")
    model.learn(768, callback=cb)
    assert cb.iteration >= 3 and all("frontier_action" in h for h in cb.label_history)
    goals = env.get_attr("goals")[0]
    assert len(goals) == 10 and np.isfinite(goals).all()
