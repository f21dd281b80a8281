import numpy as np
import pytest
import torch as th

from sb3_goalgan.goalgan import GoalBuffer, GoalGAN, difficulty_labels, goid_labels
from sb3_goalgan.goalgan.labels import GOID, TOO_EASY, TOO_HARD, success_per_goal

th.set_num_threads(1)


def test_gan_fits_positive_region_and_avoids_negatives():
    """Trained on labelled goals, generated goals concentrate in the positive region of a 2-D box."""
    rng = np.random.default_rng(0)
    low, high = np.array([-5.0, -5.0]), np.array([5.0, 5.0])
    goals = rng.uniform(low, high, size=(2000, 2)).astype(np.float32)
    # Positive region: a ring-free square in one corner, 4% of the box area.
    labels = ((goals[:, 0] > 2.0) & (goals[:, 1] > 2.0)).astype(np.float32)
    gan = GoalGAN(low, high, seed=0)
    before = gan.sample(1000)
    inside = lambda g: np.mean((g[:, 0] > 2.0) & (g[:, 1] > 2.0))  # noqa: E731
    losses = gan.train(goals, labels, n_iterations=1500)
    after = gan.sample(1000)
    assert np.isfinite(losses["d_loss"]) and np.isfinite(losses["g_loss"])
    assert inside(before) < 0.2
    assert inside(after) > 0.5  # chance is 0.09 (the positive square's share of the box)
    assert np.all(after >= low - 1e-5) and np.all(after <= high + 1e-5)
    # The discriminator scores positives above negatives.
    d = gan.discriminate(goals)
    assert d[labels == 1].mean() > d[labels == 0].mean() + 0.1


def test_gan_pretrain_fits_achieved_goals():
    low, high = np.zeros(3), np.full(3, 10.0)
    target = np.random.default_rng(1).normal([2.0, 2.0, 2.0], 0.3, size=(500, 3)).astype(np.float32)
    gan = GoalGAN(low, high, seed=1)
    gan.pretrain(target, n_iterations=800)
    samples = gan.sample(500)
    assert np.linalg.norm(samples.mean(0) - 2.0) < 1.0


def test_gan_is_seeded_and_state_round_trips():
    low, high = -np.ones(2), np.ones(2)
    goals = np.random.default_rng(0).uniform(-1, 1, size=(100, 2))
    labels = (goals[:, 0] > 0).astype(np.float32)
    a, b = GoalGAN(low, high, seed=3), GoalGAN(low, high, seed=3)
    a.train(goals, labels, 20)
    b.train(goals, labels, 20)
    np.testing.assert_array_equal(a.sample(10), b.sample(10))
    c = GoalGAN(low, high, seed=99)
    c.load_state_dict(a.state_dict())
    np.testing.assert_array_equal(a.sample(10), c.sample(10))
    a.train(goals, labels, 5)
    c.train(goals, labels, 5)
    np.testing.assert_allclose(a.sample(10), c.sample(10), rtol=1e-6)


def test_gan_bad_input():
    with pytest.raises(ValueError, match="shape"):
        GoalGAN(np.zeros(2), np.ones(3))
    with pytest.raises(ValueError, match="strictly greater"):
        GoalGAN(np.zeros(2), np.array([1.0, 0.0]))
    gan = GoalGAN(np.zeros(2), np.ones(2))
    with pytest.raises(ValueError, match="labels"):
        gan.train(np.zeros((3, 2)), np.zeros(2), 1)
    with pytest.raises(ValueError, match="empty"):
        gan.train(np.zeros((0, 2)), np.zeros(0), 1)


def test_goid_labels():
    success = np.array([0.0, 0.05, 0.1, 0.5, 0.9, 0.95, 1.0])
    np.testing.assert_array_equal(goid_labels(success), [0, 0, 1, 1, 1, 0, 0])
    np.testing.assert_array_equal(
        difficulty_labels(success), [TOO_HARD, TOO_HARD, GOID, GOID, GOID, TOO_EASY, TOO_EASY]
    )
    np.testing.assert_array_equal(goid_labels(success, r_min=0.0, r_max=0.5), [1, 1, 1, 1, 0, 0, 0])
    with pytest.raises(ValueError, match="R_min"):
        goid_labels(success, r_min=0.9, r_max=0.1)
    with pytest.raises(ValueError, match="R_min"):
        goid_labels(success, r_min=0.5, r_max=0.5)


def test_success_per_goal_pools_episodes():
    rate, counts = success_per_goal(np.array([0, 0, 2, 2, 2]), np.array([1, 0, 1, 1, 1]), n_goals=4)
    np.testing.assert_array_equal(counts, [2, 0, 3, 0])
    assert rate[0] == 0.5 and rate[2] == 1.0
    assert np.isnan(rate[1]) and np.isnan(rate[3])


def test_goal_buffer_deduplicates():
    buffer = GoalBuffer(goal_dim=2, coll_eps=0.5, seed=0)
    assert buffer.add(np.array([[0.0, 0.0], [0.1, 0.1], [1.0, 0.0]])) == 2  # (0.1, 0.1) is a near-duplicate
    assert buffer.add(np.array([[0.0, 0.4], [3.0, 3.0]])) == 1
    assert len(buffer) == 3
    goals = buffer.goals
    dists = np.linalg.norm(goals[:, None] - goals[None], axis=-1)
    assert dists[~np.eye(3, dtype=bool)].min() > 0.5
    samples = buffer.sample(50)
    assert samples.shape == (50, 2)
    assert all(any(np.allclose(s, g) for g in goals) for s in samples)
    assert GoalBuffer(2).sample(5).shape == (0, 2)


def test_goal_buffer_capacity_and_state():
    buffer = GoalBuffer(goal_dim=1, coll_eps=0.0, max_size=3, seed=0)
    buffer.add(np.arange(10, dtype=np.float32).reshape(-1, 1))
    assert len(buffer) == 3
    other = GoalBuffer(goal_dim=1, coll_eps=0.0, max_size=3, seed=5)
    other.load_state_dict(buffer.state_dict())
    np.testing.assert_array_equal(other.sample(20), buffer.sample(20))
    with pytest.raises(ValueError, match="coll_eps"):
        GoalBuffer(2, coll_eps=-1)
