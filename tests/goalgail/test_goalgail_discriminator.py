"""GoalDiscriminator: separates expert from random transitions; the gradient penalty is finite and smooths D."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from goalgail_helpers import record_fetch_reach

from sb3_goalgan.goalgail import GoalDiscriminator, discriminator_loss, gail_reward, gradient_penalty

th.set_num_threads(1)


def _dataset(disc_input: str) -> tuple[th.Tensor, th.Tensor, GoalDiscriminator]:
    """Expert FetchReach transitions vs the same states with uniformly random actions / shuffled successors."""
    demos = record_fetch_reach(4, seed=7)
    idx, _, _ = demos.transition_indices()
    rng = np.random.default_rng(0)

    def as_obs(rows: np.ndarray, goals: np.ndarray) -> dict[str, th.Tensor]:
        return {
            "observation": th.as_tensor(demos.observation[rows]),
            "achieved_goal": th.as_tensor(demos.achieved_goal[rows]),
            "desired_goal": th.as_tensor(goals),
        }

    goals = demos.desired_goal[idx]
    disc = GoalDiscriminator(10 + 3, 3, 4, disc_input=disc_input, net_arch=(64, 64))
    expert_actions = th.as_tensor(demos.actions)
    random_actions = th.as_tensor(rng.uniform(-1, 1, size=demos.actions.shape).astype(np.float32))
    random_next = rng.choice(len(demos.observation), size=len(idx))
    expert = disc.make_input(as_obs(idx, goals), as_obs(idx + 1, goals), expert_actions)
    agent = disc.make_input(as_obs(idx, goals), as_obs(random_next, goals), random_actions)
    disc.update_normalizer(th.cat([expert, agent]))
    return expert, agent, disc


@pytest.mark.parametrize("disc_input", ["s_a_g", "s_s_g"])
def test_discriminator_separates_expert_from_random(disc_input: str) -> None:
    th.manual_seed(0)
    expert, agent, disc = _dataset(disc_input)
    assert expert.shape[1] == disc.input_dim
    optimizer = th.optim.Adam(disc.parameters(), lr=1e-3)
    for _ in range(800):
        loss, stats = discriminator_loss(disc, expert, agent, grad_penalty_coef=10.0)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    # (s_s_g: some shuffled successors are near-copies of the true one, late in an episode, hence 0.65)
    assert stats["disc_acc_expert"] > 0.9 and stats["disc_acc_gen"] > 0.65
    assert stats["disc_loss"] < 0.5 and stats["disc_entropy"] < 0.65
    with th.no_grad():
        logits_e, logits_g = disc(expert), disc(agent)
    # every reward kind ranks expert transitions above agent ones
    for kind in ("log_d", "neg_log_1m_d", "logit"):
        assert gail_reward(logits_e, kind).mean() > gail_reward(logits_g, kind).mean()
    assert (gail_reward(logits_g, "log_d") <= 0).all() and (gail_reward(logits_g, "neg_log_1m_d") >= 0).all()


def test_gradient_penalty_is_finite_and_shrinks_gradients() -> None:
    th.manual_seed(1)
    expert, agent, _ = _dataset("s_s_g")

    def train(coef: float) -> tuple[GoalDiscriminator, float]:
        th.manual_seed(2)
        disc = GoalDiscriminator(13, 3, 4, disc_input="s_s_g", net_arch=(64, 64))
        disc.update_normalizer(th.cat([expert, agent]))
        optimizer = th.optim.Adam(disc.parameters(), lr=1e-3)
        for _ in range(200):
            loss, stats = discriminator_loss(disc, expert, agent, grad_penalty_coef=coef)
            assert np.isfinite(stats["disc_grad_penalty"]) and np.isfinite(loss.item())
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        x = th.cat([expert, agent]).requires_grad_(True)
        (grad,) = th.autograd.grad(disc(x).sum(), x)
        return disc, grad.norm(dim=-1).mean().item()

    _, grad_free = train(0.0)
    disc, grad_penalised = train(10.0)
    assert grad_penalised < grad_free
    gp = gradient_penalty(disc, expert, agent)
    assert gp.ndim == 0 and th.isfinite(gp)
    with pytest.raises(ValueError, match="equal shape"):
        gradient_penalty(disc, expert, agent[:-1])


def test_discriminator_bad_inputs() -> None:
    with pytest.raises(ValueError, match="disc_input"):
        GoalDiscriminator(3, 2, 2, disc_input="s_g")
    disc = GoalDiscriminator(3, 2, 2, disc_input="s_a_g", use_achieved_goal=False)
    obs = {"observation": th.zeros(4, 3), "achieved_goal": th.zeros(4, 2), "desired_goal": th.zeros(4, 2)}
    with pytest.raises(ValueError, match="needs actions"):
        disc.make_input(obs, obs, None)
    with pytest.raises(ValueError, match="gail reward"):
        gail_reward(th.zeros(2, 1), "exp")
