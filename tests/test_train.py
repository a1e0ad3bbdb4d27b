"""The training loop: warm-up, noise schedule, determinism and exact resume from a checkpoint."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("gymnasium")

from auvctl.compose import option_config  # noqa: E402
from auvctl.rl import TrackingEnv  # noqa: E402
from auvctl.rl.train import Trainer  # noqa: E402


def ddpg(**changes):
    """conf/trainer/ddpg.yaml (Table 1) with ``changes``."""
    return dataclasses.replace(option_config("trainer", "ddpg"), **changes)


SETTINGS = ddpg(actor_hidden=[16, 16], critic_hidden=[16, 16], batch_size=16, buffer_size=500, episodes=4,
                         warmup_steps=20)


def make_trainer() -> Trainer:
    return Trainer(TrackingEnv(("sim.duration=0.3", "env.policy_period=2")), SETTINGS, seed=7)


def actor_params(trainer: Trainer) -> list[np.ndarray]:
    return [p.detach().numpy().copy() for p in trainer.agent.actor.parameters()]


def test_noise_decays_from_0_2_to_0_1():
    t = Trainer.__new__(Trainer)
    t.settings = ddpg(episodes=200)
    assert t.noise_sigma(0) == pytest.approx(0.2)
    assert t.noise_sigma(199) == pytest.approx(0.1)
    assert t.noise_sigma(99) == pytest.approx(0.2 - 0.1 * 99 / 199)


def test_episodes_run_and_record():
    trainer = make_trainer()
    stats = trainer.train()
    assert [s.episode for s in stats] == [0, 1, 2, 3]
    assert all(s.steps == 15 for s in stats)  # 0.3 s / (2 x 0.01 s)
    assert stats[-1].termination == "truncated"
    assert trainer.state.global_step == 60 and trainer.buffer.size == 60
    assert np.isfinite(stats[-1].critic_loss)


def test_same_seed_same_result():
    a, b = make_trainer(), make_trainer()
    a.train()
    b.train()
    for pa, pb in zip(actor_params(a), actor_params(b), strict=True):
        np.testing.assert_array_equal(pa, pb)


def test_resume_equals_training_straight_through(tmp_path):
    straight = make_trainer()
    straight.train()
    first = make_trainer()
    first.train(until_episode=2)
    first.save(tmp_path / "ckpt.pt")
    resumed = make_trainer()
    resumed.load(tmp_path / "ckpt.pt")
    assert resumed.state.episode == 2
    resumed.train()
    for pa, pb in zip(actor_params(straight), actor_params(resumed), strict=True):
        np.testing.assert_array_equal(pa, pb)
    assert [s.episode_return for s in straight.state.history] == [s.episode_return for s in resumed.state.history]


@pytest.mark.parametrize("name", ["ddpg", "td3"])
def test_trainer_configs(name):
    from auvctl.compose import compose_config

    trainer = Trainer.from_config(compose_config("train", [f"trainer={name}", "seed=3"]))
    cfg = trainer.settings
    assert trainer.agent.actor.net[0].out_features == 128 and cfg.batch_size == 128 and cfg.episodes == 200
    assert len(trainer.agent.critics) == (2 if name == "td3" else 1) and cfg.policy_delay == (2 if name == "td3" else 1)
    assert (cfg.noise_start, cfg.noise_end) == (0.2, 0.1) and trainer.seed == 3


# --- a checkpoint a user was handed (issue 16, item 1) ----------------------------------------


class _Payload:
    """Pickles as a call of os.system: what a crafted checkpoint would run on load."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        import os

        return os.system, (f"touch {self.marker}",)


def test_a_checkpoint_that_would_run_code_is_refused_unread(tmp_path):
    from auvctl.rl.train import CHECKPOINT_FORMAT, CHECKPOINT_VERSION, CheckpointError

    trainer = make_trainer()
    trainer.train(2)
    good = tmp_path / "good.pt"
    trainer.save(good)
    marker = tmp_path / "pwned"
    payload = torch.load(good, weights_only=True)
    payload["state"]["history"] = _Payload(marker)  # everything else a valid checkpoint
    crafted = tmp_path / "crafted.pt"
    torch.save(payload, crafted)
    whole = tmp_path / "whole.pt"
    torch.save(_Payload(marker), whole)
    for path in (crafted, whole):
        with pytest.raises(CheckpointError, match="refused unread"):
            make_trainer().load(path)
    assert not marker.exists()
    # a plain dict that is not ours, junk bytes, an empty file, another format version
    torch.save({"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION + 1}, tmp_path / "future.pt")
    torch.save({"weights": torch.zeros(3)}, tmp_path / "other.pt")
    (tmp_path / "junk.pt").write_bytes(np.random.default_rng(0).bytes(4096))
    (tmp_path / "empty.pt").write_bytes(b"")
    for name, rule in (("future", "format version"), ("other", "not an auvctl training checkpoint"),
                       ("junk", "not a readable checkpoint"), ("empty", "not a readable checkpoint")):
        with pytest.raises(CheckpointError, match=rule):
            make_trainer().load(tmp_path / f"{name}.pt")


def test_a_checkpoint_of_another_agent_is_refused(tmp_path):
    from auvctl.rl.train import CheckpointError

    trainer = make_trainer()
    trainer.train(2)
    trainer.save(tmp_path / "c.pt")
    wide = ddpg(actor_hidden=[32, 16], critic_hidden=[16, 16], batch_size=16, buffer_size=500, episodes=4,
                         warmup_steps=20)
    other = Trainer(TrackingEnv(("sim.duration=0.3", "env.policy_period=2")), wide, seed=7)
    with pytest.raises(CheckpointError, match="not a checkpoint of this trainer"):
        other.load(tmp_path / "c.pt")
    small = ddpg(actor_hidden=[16, 16], critic_hidden=[16, 16], batch_size=16, buffer_size=10, episodes=4,
                          warmup_steps=20)
    with pytest.raises(CheckpointError, match="does not fit"):
        Trainer(TrackingEnv(("sim.duration=0.3", "env.policy_period=2")), small, seed=7).load(tmp_path / "c.pt")
