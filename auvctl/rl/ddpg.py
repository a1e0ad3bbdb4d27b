"""DDPG and TD3 from one agent (spec 9, paper Sec. 3.3-3.4 and Table 1), CleanRL style.

Actor 36 -> 128 -> 64 -> 6 (ReLU, tanh out: actions in [-1, 1]); critic: state -> 128
(ReLU), the action concatenated at the second layer, -> 64 (ReLU) -> 1. Adam for both.
TD3 (the paper's own suggestion, Sec. 5.1) adds twin critics (the minimum in the target),
a delayed policy update and target-policy smoothing. One update:

    a' = clip(actor_targ(s') + clip(N(0, sigma_t), -c, c), -1, 1)      (sigma_t = 0 for DDPG)
    y  = r + gamma (1 - terminated) min_i Q_i,targ(s', a')           (bootstraps through truncation)
    critic loss = sum_i mean (Q_i(s, a) - y)^2
    every policy_delay updates: actor loss = -mean Q_1(s, actor(s)), then
    theta_targ <- (1 - tau) theta_targ + tau theta                    (Polyak)
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F  # noqa: N812 - torch's own convention
from torch.optim.adam import adam

if TYPE_CHECKING:
    from auvctl.schema import TrainerConfig


# The forward passes call F.linear on parameter tuples taken once: the same arithmetic as
# nn.Sequential / nn.Linear, without ~5 us of module dispatch per layer (an update makes 15
# layer calls). The parameters stay the modules' own (optimisers, state_dict, load_state_dict
# all update them in place), so the tuples never go stale.


class Actor(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, int]) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(obs_dim, hidden[0]), nn.ReLU(), nn.Linear(hidden[0], hidden[1]), nn.ReLU(),
                                 nn.Linear(hidden[1], act_dim), nn.Tanh())
        self.weights = tuple(self.net.parameters())  # w0, b0, w1, b1, w2, b2

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        w0, b0, w1, b1, w2, b2 = self.weights
        h = torch.relu(F.linear(obs, w0, b0))
        h = torch.relu(F.linear(h, w1, b1))
        return torch.tanh(F.linear(h, w2, b2))


class Critic(nn.Module):
    """Q(s, a) with the action entering at the second layer (the paper's architecture)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, int]) -> None:
        super().__init__()
        self.state = nn.Linear(obs_dim, hidden[0])
        self.joint = nn.Linear(hidden[0] + act_dim, hidden[1])
        self.out = nn.Linear(hidden[1], 1)
        self.weights = (*self.state.parameters(), *self.joint.parameters(), *self.out.parameters())

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        w0, b0, w1, b1, w2, b2 = self.weights
        h = torch.relu(F.linear(obs, w0, b0))
        h = torch.relu(F.linear(torch.cat([h, act], dim=-1), w1, b1))
        return F.linear(h, w2, b2).squeeze(-1)


class ReplayBuffer:
    """A ring buffer of (s, a, r, s', terminated); truncation is not stored: it bootstraps."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int) -> None:
        self.capacity = int(capacity)
        self.obs = np.zeros((self.capacity, obs_dim), np.float32)
        self.act = np.zeros((self.capacity, act_dim), np.float32)
        self.rew = np.zeros(self.capacity, np.float32)
        self.next_obs = np.zeros((self.capacity, obs_dim), np.float32)
        self.terminated = np.zeros(self.capacity, np.float32)
        self.ptr = 0
        self.size = 0

    def add(self, obs, act, rew: float, next_obs, terminated: bool) -> None:
        i = self.ptr
        self.obs[i], self.act[i], self.rew[i], self.next_obs[i], self.terminated[i] = (
            obs, act, rew, next_obs, float(terminated))
        self.ptr = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, rng: np.random.Generator, batch: int) -> tuple[torch.Tensor, ...]:
        idx = rng.integers(0, self.size, batch)
        return tuple(torch.from_numpy(a[idx]) for a in (self.obs, self.act, self.rew, self.next_obs, self.terminated))


class Agent:
    """Networks, targets and optimisers of DDPG (or TD3) with one update rule.

    ``settings`` is a :class:`~auvctl.schema.TrainerConfig` (``trainer=ddpg|td3``).
    """

    def __init__(self, settings: TrainerConfig, obs_dim: int = 36, act_dim: int = 6, seed: int = 0) -> None:
        self.s = settings
        self.obs_dim, self.act_dim = obs_dim, act_dim
        torch.manual_seed(seed)
        actor_hidden, critic_hidden = tuple(settings.actor_hidden), tuple(settings.critic_hidden)
        n_critics = 2 if settings.twin_critics else 1
        self.actor = Actor(obs_dim, act_dim, actor_hidden)
        self.critics = nn.ModuleList(Critic(obs_dim, act_dim, critic_hidden) for _ in range(n_critics))
        self.actor_targ = Actor(obs_dim, act_dim, actor_hidden)
        self.critics_targ = nn.ModuleList(Critic(obs_dim, act_dim, critic_hidden) for _ in range(n_critics))
        self.actor_targ.load_state_dict(self.actor.state_dict())
        self.critics_targ.load_state_dict(self.critics.state_dict())
        for p in (*self.actor_targ.parameters(), *self.critics_targ.parameters()):
            p.requires_grad_(False)
        # fused: one kernel for all parameters; on this CPU ~0.5 ms of a ~2.6 ms update
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=settings.lr_actor, fused=True)
        self.critic_opt = torch.optim.Adam(self.critics.parameters(), lr=settings.lr_critic, fused=True)
        self.updates = 0
        # parameter lists built once: walking the modules costs ~0.2 ms per update here
        self._actor_params = list(self.actor.parameters())
        self._critics_params = list(self.critics.parameters())
        self._critic_params = list(self.critics[0].parameters())
        self._polyak = [(list(targ.parameters()), list(online.parameters()))
                        for targ, online in ((self.actor_targ, self.actor), (self.critics_targ, self.critics))]
        # numpy views of the actor's weights (shared memory: every in-place update shows)
        self._actor_arrays = [p.detach().numpy() for p in self.actor.weights]

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic policy, in [-1, 1], for one observation or a batch: the actor's
        forward pass in numpy on its own weights (one row: ~5x cheaper than torch's dispatch)."""
        w0, b0, w1, b1, w2, b2 = self._actor_arrays
        h = np.maximum(np.asarray(obs, dtype=np.float32) @ w0.T + b0, 0.0)
        h = np.maximum(h @ w1.T + b1, 0.0)
        return np.tanh(h @ w2.T + b2)

    @torch.no_grad()
    def td_target(self, rew: torch.Tensor, next_obs: torch.Tensor, terminated: torch.Tensor) -> torch.Tensor:
        """y = r + gamma (1 - terminated) min_i Q_i,targ(s', a'), with TD3's smoothing when enabled."""
        next_act = self.actor_targ(next_obs)
        if self.s.target_noise > 0:
            noise = (torch.randn_like(next_act) * self.s.target_noise).clamp(-self.s.target_noise_clip,
                                                                           self.s.target_noise_clip)
            next_act = (next_act + noise).clamp(-1.0, 1.0)
        q_next = self.critics_targ[0](next_obs, next_act)
        for q in self.critics_targ[1:]:
            q_next = torch.minimum(q_next, q(next_obs, next_act))
        return rew + self.s.gamma * (1.0 - terminated) * q_next

    def update(self, batch: tuple[torch.Tensor, ...]) -> dict[str, float]:
        obs, act, rew, next_obs, terminated = batch
        y = self.td_target(rew, next_obs, terminated)
        critic_loss = F.mse_loss(self.critics[0](obs, act), y)
        for q in self.critics[1:]:
            critic_loss = critic_loss + F.mse_loss(q(obs, act), y)
        _clear_grads(self._critics_params)
        critic_loss.backward()
        adam_step(self.critic_opt, self._critics_params)
        self.updates += 1
        losses = {"critic_loss": float(critic_loss.detach())}
        if self.updates % self.s.policy_delay == 0:
            for p in self._critic_params:  # the actor step needs dQ/da, not the critic's weight gradients
                p.requires_grad_(False)
            actor_loss = -self.critics[0](obs, self.actor(obs)).mean()
            _clear_grads(self._actor_params)
            actor_loss.backward()
            for p in self._critic_params:
                p.requires_grad_(True)
            adam_step(self.actor_opt, self._actor_params)
            self.soft_update()
            losses["actor_loss"] = float(actor_loss.detach())
        return losses

    @torch.no_grad()
    def soft_update(self) -> None:
        """theta_targ <- (1 - tau) theta_targ + tau theta, for the actor and every critic."""
        for targ, online in self._polyak:
            torch._foreach_lerp_(targ, online, self.s.tau)


def _clear_grads(params: list[torch.Tensor]) -> None:
    """Optimizer.zero_grad(set_to_none=True) without its profiler scope (~40 us per call here)."""
    for p in params:
        p.grad = None


def adam_step(opt: torch.optim.Adam, params: list[torch.Tensor]) -> None:
    """``opt.step()`` for a one-group Adam whose ``params`` all have gradients, made through
    ``torch.optim.adam.adam`` (the functional form Adam.step itself calls) on the optimiser's
    own state: the same update, bit for bit (tested), without ~40 us of step() bookkeeping
    (hooks, profiler scope, regrouping) per call. The first step, which creates the state,
    and any unusual setting go through ``opt.step()``."""
    group = opt.param_groups[0]
    if len(opt.state) < len(params) or group["amsgrad"] or group["capturable"] or len(opt.param_groups) != 1:
        opt.step()
        return
    state = [opt.state[p] for p in params]
    beta1, beta2 = group["betas"]
    adam(params, [p.grad for p in params], [s["exp_avg"] for s in state], [s["exp_avg_sq"] for s in state], [],
         [s["step"] for s in state], foreach=group["foreach"], fused=group["fused"],
         decoupled_weight_decay=group["decoupled_weight_decay"], amsgrad=False, beta1=beta1, beta2=beta2,
         lr=group["lr"], weight_decay=group["weight_decay"], eps=group["eps"], maximize=group["maximize"])
