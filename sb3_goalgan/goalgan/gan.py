"""The Goal GAN: a least-squares GAN over goals, trained with GOID labels.

Florensa, Held, Geng, Abbeel, "Automatic Goal Generation for Reinforcement Learning Agents", ICML 2018,
Section 4.2, Eq. (4)-(5). With labels ``y_g`` (1 = goal of intermediate difficulty) the discriminator
minimises

    E_data[ y_g (D(g) - b)^2 + (1 - y_g) (D(g) - a)^2 ] + E_z[ (D(G(z)) - a)^2 ]

and the generator minimises ``E_z[(D(G(z)) - c)^2]``. The paper uses a = -1, b = 1, c = 0; the original
code used c = 1, so ``c`` is a parameter. Goals are normalised to [-1, 1] per dimension for the GAN.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch as th
from torch import nn

from sb3_goalgan.goals.base import check_bounds, check_goals


def _mlp(in_dim: int, hidden: list[int], out_dim: int, activation: type[nn.Module], **act_kwargs: Any) -> nn.Sequential:
    layers: list[nn.Module] = []
    last = in_dim
    for size in hidden:
        layers += [nn.Linear(last, size), activation(**act_kwargs)]
        last = size
    layers.append(nn.Linear(last, out_dim))
    return nn.Sequential(*layers)


class GoalGAN:
    """LSGAN generator and discriminator over a box-shaped goal space.

    :param goal_low: lower bound of the goal space, shape ``(goal_dim,)``
    :param goal_high: upper bound of the goal space, shape ``(goal_dim,)``
    :param noise_dim: dimension of the generator's input noise z ~ N(0, I) (paper: 4)
    :param generator_hidden: generator MLP sizes (ReLU); output is tanh, i.e. inside the bounds
    :param discriminator_hidden: discriminator MLP sizes (leaky ReLU 0.1); linear output
    :param a: LSGAN target for negative / generated goals in the discriminator loss
    :param b: LSGAN target for positive (GOID) goals
    :param c: the value the generator wants the discriminator to output on generated goals
    :param lr: RMSProp learning rate of both networks
    :param batch_size: GAN minibatch size
    :param device: torch device
    :param seed: seeds the GAN's own torch and numpy generators (the networks' initial weights too)
    """

    def __init__(
        self,
        goal_low: np.ndarray,
        goal_high: np.ndarray,
        noise_dim: int = 4,
        generator_hidden: list[int] | None = None,
        discriminator_hidden: list[int] | None = None,
        a: float = -1.0,
        b: float = 1.0,
        c: float = 0.0,
        lr: float = 1e-3,
        batch_size: int = 64,
        device: str | th.device = "cpu",
        seed: int | None = None,
    ):
        # Finite and strictly ordered: the GAN normalises goals by (goal_high - goal_low).
        self.goal_low, self.goal_high = check_bounds(goal_low, goal_high, owner="GoalGAN")
        if noise_dim < 1 or batch_size < 1:
            raise ValueError(f"GoalGAN: noise_dim and batch_size must be >= 1, got {noise_dim} and {batch_size}")
        self.goal_dim = int(self.goal_low.shape[0])
        self.noise_dim = noise_dim
        self.a, self.b, self.c = a, b, c
        self.batch_size = batch_size
        self.device = th.device(device)
        self.torch_rng = th.Generator(device="cpu")
        self.torch_rng.manual_seed(int(np.random.SeedSequence(seed).generate_state(1)[0]))
        self.rng = np.random.default_rng(seed)
        with th.random.fork_rng(devices=[]):
            th.manual_seed(int(self.rng.integers(2**31)))
            self.generator = _mlp(noise_dim, generator_hidden or [256, 256], self.goal_dim, nn.ReLU).to(self.device)
            self.generator.append(nn.Tanh())
            self.discriminator = _mlp(
                self.goal_dim, discriminator_hidden or [128, 128], 1, nn.LeakyReLU, negative_slope=0.1
            ).to(self.device)
        self.generator_optimizer = th.optim.RMSprop(self.generator.parameters(), lr=lr)
        self.discriminator_optimizer = th.optim.RMSprop(self.discriminator.parameters(), lr=lr)

    # -- normalisation: the GAN lives in [-1, 1]^goal_dim --------------------------------------------------
    def normalize(self, goals: np.ndarray) -> np.ndarray:
        return 2.0 * (np.asarray(goals, dtype=np.float32) - self.goal_low) / (self.goal_high - self.goal_low) - 1.0

    def unnormalize(self, goals: np.ndarray) -> np.ndarray:
        return self.goal_low + (np.asarray(goals, dtype=np.float32) + 1.0) * 0.5 * (self.goal_high - self.goal_low)

    def _noise(self, n: int) -> th.Tensor:
        return th.randn(n, self.noise_dim, generator=self.torch_rng).to(self.device)

    def sample(self, n: int) -> np.ndarray:
        """``n`` generated goals in env units, shape ``(n, goal_dim)``."""
        with th.no_grad():
            out = self.generator(self._noise(n)).cpu().numpy()
        return self.unnormalize(out)

    def discriminate(self, goals: np.ndarray) -> np.ndarray:
        """Discriminator output D(g) for goals in env units, shape ``(n,)``."""
        goals = check_goals(goals, self.goal_dim, owner="GoalGAN.discriminate")
        with th.no_grad():
            x = th.as_tensor(self.normalize(goals), device=self.device)
            return self.discriminator(x).squeeze(-1).cpu().numpy()

    def train(self, goals: np.ndarray, labels: np.ndarray, n_iterations: int) -> dict[str, float]:
        """Run ``n_iterations`` alternating discriminator / generator steps on labelled goals.

        :param goals: goals in env units, shape ``(n, goal_dim)``
        :param labels: 1 for goals the generator should produce (GOID), 0 otherwise, shape ``(n,)``
        :param n_iterations: number of minibatch steps (the original code used 200-300 per outer iteration)
        :return: mean discriminator and generator losses over the iterations (NaN if the GAN has diverged: the
            caller, :class:`~sb3_goalgan.goalgan.callback.GoalGANCallback`, reports it)
        :raises ValueError: goals of the wrong shape or not finite, labels not matching them
        """
        goals = check_goals(goals, self.goal_dim, owner="GoalGAN.train")
        labels = np.asarray(labels, dtype=np.float32)
        if labels.ndim != 1 or len(goals) != len(labels):
            raise ValueError(f"GoalGAN.train: labels must have shape ({len(goals)},) like goals, got {labels.shape}")
        if not np.isfinite(labels).all():
            raise ValueError("GoalGAN.train: labels must be finite")
        if len(goals) == 0:
            raise ValueError("GoalGAN.train: cannot train the GAN on an empty goal set")
        x_all = th.as_tensor(self.normalize(goals), device=self.device)
        y_all = th.as_tensor(labels, device=self.device)
        d_losses, g_losses = [], []
        for _ in range(n_iterations):
            idx = self.rng.integers(len(goals), size=self.batch_size)
            x, y = x_all[idx], y_all[idx]
            fake = self.generator(self._noise(self.batch_size))

            d_real = self.discriminator(x).squeeze(-1)
            d_fake = self.discriminator(fake.detach()).squeeze(-1)
            d_loss = (y * (d_real - self.b) ** 2 + (1 - y) * (d_real - self.a) ** 2).mean() + (
                (d_fake - self.a) ** 2
            ).mean()
            self.discriminator_optimizer.zero_grad()
            d_loss.backward()
            self.discriminator_optimizer.step()

            g_loss = ((self.discriminator(fake).squeeze(-1) - self.c) ** 2).mean()
            self.generator_optimizer.zero_grad()
            g_loss.backward()
            self.generator_optimizer.step()
            d_losses.append(d_loss.item())
            g_losses.append(g_loss.item())
        return {"d_loss": float(np.mean(d_losses)), "g_loss": float(np.mean(g_losses))}

    def pretrain(self, goals: np.ndarray, n_iterations: int) -> dict[str, float]:
        """Fit the generator to ``goals`` (all positive): the paper initialises the GAN from goals
        the untrained policy already reaches (Section 4.3)."""
        goals = check_goals(goals, self.goal_dim, owner="GoalGAN.pretrain")
        return self.train(goals, np.ones(len(goals), dtype=np.float32), n_iterations)

    # -- persistence -------------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            "generator": self.generator.state_dict(),
            "discriminator": self.discriminator.state_dict(),
            "generator_optimizer": self.generator_optimizer.state_dict(),
            "discriminator_optimizer": self.discriminator_optimizer.state_dict(),
            "torch_rng": self.torch_rng.get_state(),
            "numpy_rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        # Optimiser.load_state_dict keeps the given tensors when device and dtype match: copy, so two GANs never
        # share (and both update in place) one set of RMSProp statistics.
        state = copy.deepcopy(state)
        self.generator.load_state_dict(state["generator"])
        self.discriminator.load_state_dict(state["discriminator"])
        self.generator_optimizer.load_state_dict(state["generator_optimizer"])
        self.discriminator_optimizer.load_state_dict(state["discriminator_optimizer"])
        self.torch_rng.set_state(state["torch_rng"])
        self.rng.bit_generator.state = state["numpy_rng"]
