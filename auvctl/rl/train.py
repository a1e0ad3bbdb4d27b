"""The training loop of the gain tuner: warm-up, exploration noise, one update per env step,
and checkpoints that resume exactly (spec 9).

A checkpoint, written at episode boundaries, holds everything the next episode depends on:
networks, targets, optimisers, the replay buffer, the numpy and torch RNG states and the
counters. Episode e resets the environment with seed ``seed * 1_000_003 + e``, so the
environment needs no saved state. N episodes straight equal N/2, save, load, N/2.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from auvctl.rl.ddpg import Agent, ReplayBuffer

if TYPE_CHECKING:
    from auvctl.schema import TrainerConfig


@dataclass
class EpisodeStats:
    episode: int
    steps: int
    episode_return: float
    termination: str  # "", "error_limit", "diverged" or "truncated"
    mean_abs_error: float
    noise_sigma: float
    critic_loss: float
    actor_loss: float
    max_abs_error: float = float("nan")  # the largest pose error of the episode


@dataclass
class TrainerState:
    """Counters of the run (saved with every checkpoint)."""

    episode: int = 0
    global_step: int = 0
    history: list[EpisodeStats] = field(default_factory=list)


class Trainer:
    """Trains an :class:`Agent` on ``env`` with the settings of a ``TrainerConfig`` and a seed."""

    BUFFER_ARRAYS = ("obs", "act", "rew", "next_obs", "terminated")

    def __init__(self, env: Any, settings: TrainerConfig, seed: int = 0) -> None:
        torch.set_num_threads(settings.threads)
        self.env = env
        self.settings = settings
        self.seed = int(seed)
        obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
        self.agent = Agent(settings, obs_dim, act_dim, seed=self.seed)
        self.buffer = ReplayBuffer(settings.buffer_size, obs_dim, act_dim)
        self.rng = np.random.default_rng(self.seed)
        self.state = TrainerState()

    @classmethod
    def from_config(cls, cfg: Any) -> Trainer:
        """The tuning environment and the agent of a composed train config."""
        from auvctl.rl.env import TrackingEnv

        return cls(TrackingEnv(config=cfg), cfg.trainer, cfg.seed)

    def noise_sigma(self, episode: int) -> float:
        s = self.settings
        frac = episode / max(s.episodes - 1, 1)
        return s.noise_start + (s.noise_end - s.noise_start) * min(frac, 1.0)

    def run_episode(self) -> EpisodeStats:
        """One training episode: act, store (terminated only: truncation bootstraps), update."""
        s, agent, st = self.settings, self.agent, self.state
        sigma = self.noise_sigma(st.episode)
        obs, _ = self.env.reset(seed=self.seed * 1_000_003 + st.episode)
        ret, steps, losses, errors, worst = 0.0, 0, {}, [], 0.0
        termination = ""
        while True:
            if st.global_step < s.warmup_steps:
                action = self.rng.uniform(-1.0, 1.0, agent.act_dim).astype(np.float32)
            else:
                action = np.clip(agent.act(obs) + self.rng.normal(0.0, sigma, agent.act_dim), -1.0, 1.0)
                action = action.astype(np.float32)
            next_obs, reward, terminated, truncated, info = self.env.step(action)
            self.buffer.add(obs, action, reward, next_obs, terminated)
            obs = next_obs
            ret += reward
            steps += 1
            st.global_step += 1
            errors.append(info.get("mean_abs_error", np.nan))
            worst = max(worst, info.get("max_abs_error", np.nan))
            if self.buffer.size >= agent.s.batch_size and st.global_step > s.warmup_steps:
                for _ in range(s.updates_per_step):
                    losses = agent.update(self.buffer.sample(self.rng, agent.s.batch_size))
            if terminated or truncated:
                termination = info.get("termination", "") if terminated else "truncated"
                break
        stats = EpisodeStats(st.episode, steps, float(ret), termination, float(np.nanmean(errors)), sigma,
                             float(losses.get("critic_loss", np.nan)), float(losses.get("actor_loss", np.nan)),
                             float(worst))
        st.history.append(stats)
        st.episode += 1
        return stats

    def train(self, until_episode: int | None = None) -> list[EpisodeStats]:
        until = self.settings.episodes if until_episode is None else until_episode
        done = []
        while self.state.episode < until:
            done.append(self.run_episode())
        return done

    # --- checkpoints ------------------------------------------------------------------------

    def save(self, path: str | Path) -> None:
        """Everything the next episode depends on, in one file (written atomically)."""
        a = self.agent
        payload = {
            "actor": a.actor.state_dict(), "critics": a.critics.state_dict(),
            "actor_targ": a.actor_targ.state_dict(), "critics_targ": a.critics_targ.state_dict(),
            "actor_opt": a.actor_opt.state_dict(), "critic_opt": a.critic_opt.state_dict(), "updates": a.updates,
            # the filled part only: a 10^6 buffer is 320 MB, 200 episodes fill 64 MB of it
            "buffer": {**{k: getattr(self.buffer, k)[:self.buffer.size] for k in self.BUFFER_ARRAYS},
                       "ptr": self.buffer.ptr, "size": self.buffer.size},
            "rng": self.rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
            "state": self.state, "seed": self.seed,
        }
        path = Path(path)
        tmp = path.with_suffix(path.suffix + ".tmp")
        with open(tmp, "wb") as fh:
            torch.save(payload, fh, pickle_protocol=pickle.HIGHEST_PROTOCOL)
        tmp.replace(path)

    def load(self, path: str | Path) -> None:
        payload = torch.load(path, weights_only=False)
        a = self.agent
        a.actor.load_state_dict(payload["actor"])
        a.critics.load_state_dict(payload["critics"])
        a.actor_targ.load_state_dict(payload["actor_targ"])
        a.critics_targ.load_state_dict(payload["critics_targ"])
        a.actor_opt.load_state_dict(payload["actor_opt"])
        a.critic_opt.load_state_dict(payload["critic_opt"])
        a.updates = payload["updates"]
        saved = payload["buffer"]
        for key in self.BUFFER_ARRAYS:
            getattr(self.buffer, key)[:saved["size"]] = saved[key]
        self.buffer.ptr, self.buffer.size = saved["ptr"], saved["size"]
        self.rng.bit_generator.state = payload["rng"]
        torch.set_rng_state(payload["torch_rng"])
        self.state = payload["state"]
