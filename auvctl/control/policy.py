"""The gain policy's file format: a small numpy MLP and what it was trained against.

One ``.npz`` (no pickle): the actor's dense layers ``w0 b0 w1 b1 w2 b2`` (36 -> H0 -> H1 -> 6,
ReLU, tanh), the observation scales, the action ranges (Table 3's box by default), the policy
period, the time step and a JSON ``meta``. A residual policy (model.md §7.3) also holds the
open-loop schedule it modulates (``base_gains``, ``base_starts``) and its log-range ``residual``.
Evaluating it needs neither torch nor pickle.
A ``runs:/`` source is the application's to fetch: :func:`load_policy` takes the function that
does (``fetch``), so the library never reaches for the tracking store itself.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from auvctl.errors import ArtifactError, ConfigError
from auvctl.options import GAIN_NAMES

ACTION_NAMES = GAIN_NAMES
OBS_SIZE = 36
ACT_SIZE = 6
POLICY_FILE = "policy.npz"
MAX_POWER = 0.99  # a residual policy's reaching-law power a (the last action) stays below 1 (Eq. 13)


def observation_scale(scale_e: np.ndarray, scale_e_dot: np.ndarray, h: float) -> np.ndarray:
    """The 36 divisors of Eq. 25's blocks [e, e_dot, int e, int e_dot, e(t-h), e_dot(t-h)]."""
    se, sd = np.asarray(scale_e, dtype=np.float64), np.asarray(scale_e_dot, dtype=np.float64)
    return np.concatenate([se, sd, se * h, sd * h, se, sd])


def gains_from_action(action: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """lo + (a + 1)(hi - lo) / 2 for a clipped to [-1, 1]; works on (6,) and (B, 6)."""
    a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    return low + (a + 1.0) * (high - low) / 2.0


def base_phase(starts: np.ndarray, t: float, dt: float) -> int:
    """The phase of an open-loop schedule at the sample of time t (model.md §6.8)."""
    from auvctl.control.sliding_mode import phase_samples

    return int(np.sum(phase_samples(starts, dt) <= round(float(t) / dt)) - 1)


def residual_gains(action: np.ndarray, base: np.ndarray, residual: float) -> np.ndarray:
    """A residual policy's gains (model.md §7.3): the schedule's gains of this phase (6 rows, 6
    DOFs) times exp(residual a), a clipped to [-1, 1]; (6,) -> (6, 6) and (B, 6) -> (B, 6, 6)."""
    a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    gains = base * np.exp(residual * a)[..., :, None]
    gains[..., ACT_SIZE - 1, :] = np.minimum(gains[..., ACT_SIZE - 1, :], MAX_POWER)  # a: Eq. 13's power < 1
    return gains


# --- the policy ---------------------------------------------------------------------------


class PolicyError(ValueError):
    """A policy file that cannot be used: missing, corrupt, or of the wrong shape."""


class GainPolicy:
    """The trained actor (36 -> H0 -> H1 -> 6, ReLU, tanh) with what it was trained against:
    the observation scales, the action ranges, the policy period and the time step."""

    KEYS = ("w0", "b0", "w1", "b1", "w2", "b2", "obs_scale", "action_low", "action_high", "policy_period", "dt")
    RESIDUAL_KEYS = ("residual", "base_gains", "base_starts")  # a residual policy's, all or none

    def __init__(self, weights: list[np.ndarray], obs_scale: np.ndarray, action_low: np.ndarray,
                 action_high: np.ndarray, policy_period: int, dt: float, meta: dict[str, Any] | None = None,
                 residual: float = 0.0, base_gains: np.ndarray | None = None, base_starts: np.ndarray | None = None):
        """``residual`` > 0: a residual policy on the open-loop schedule ``base_gains`` (K, 6, 6:
        phase, action row, DOF) from ``base_starts`` (K,) s; its gains are the phase's times
        exp(residual a). 0: the action maps onto [action_low, action_high] (Eq. 25's policy)."""
        self.weights = [np.asarray(w, dtype=np.float64) for w in weights]
        self.obs_scale = np.asarray(obs_scale, dtype=np.float64)
        self.action_low = np.asarray(action_low, dtype=np.float64)
        self.action_high = np.asarray(action_high, dtype=np.float64)
        self.policy_period = int(policy_period)
        self.dt = float(dt)
        self.meta = dict(meta or {})
        self.residual = float(residual)
        self.base_gains = None if base_gains is None else np.asarray(base_gains, dtype=np.float64)
        self.base_starts = None if base_starts is None else np.asarray(base_starts, dtype=np.float64)
        _check_policy(self)

    @classmethod
    def from_actor(cls, actor: Any, env: Any, dt: float, meta: dict[str, Any] | None = None,
                   base: tuple[np.ndarray, np.ndarray] | None = None) -> GainPolicy:
        """From a torch :class:`~auvctl.rl.ddpg.Actor` and the env config it was trained with
        (``base``: the schedule a residual policy modulates, :func:`schedule_of`)."""
        linear = [m for m in actor.net if hasattr(m, "weight")]
        weights = []
        for layer in linear:
            weights += [layer.weight.detach().cpu().numpy(), layer.bias.detach().cpu().numpy()]
        scale = observation_scale(env.obs_scale_e, env.obs_scale_e_dot, env.policy_period * dt)
        residual = float(getattr(env, "residual", 0.0))
        gains, starts = (None, None) if residual == 0 or base is None else base
        return cls(weights, scale, env.action_low, env.action_high, env.policy_period, dt, meta, residual, gains,
                   starts)

    @property
    def is_residual(self) -> bool:
        return self.residual > 0

    def gain_rows(self, obs: np.ndarray, t: float) -> np.ndarray:
        """The six parameters per DOF, (B, 6, 6) [member, action row, DOF], for observations
        (B, 36) at time t: Eq. 25's policy's shared by the DOFs, or a residual policy's."""
        actions = self.actions(np.atleast_2d(obs))
        if not self.is_residual:
            return np.repeat(gains_from_action(actions, self.action_low, self.action_high)[:, :, None], 6, axis=2)
        base = self.base_gains[base_phase(self.base_starts, t, self.dt)]
        return residual_gains(actions, base, self.residual)

    def actions(self, obs: np.ndarray) -> np.ndarray:
        """The actor's actions in [-1, 1] for observations (B, 36) or (36,)."""
        w0, b0, w1, b1, w2, b2 = self.weights
        hid = np.maximum(obs @ w0.T + b0, 0.0)
        hid = np.maximum(hid @ w1.T + b1, 0.0)
        return np.tanh(hid @ w2.T + b2)

    def gains(self, obs: np.ndarray) -> np.ndarray:
        """(lam1, mu, xi, lam, beta, a) for observations (B, 36) or (36,)."""
        return gains_from_action(self.actions(obs), self.action_low, self.action_high)

    def save(self, path: str | Path) -> Path:
        """One .npz (no pickle); a folder gets ``policy.npz`` inside. Written atomically."""
        path = Path(path)
        if path.suffix != ".npz":
            path.mkdir(parents=True, exist_ok=True)
            path = path / POLICY_FILE
        arrays = dict(zip(("w0", "b0", "w1", "b1", "w2", "b2"), self.weights, strict=True))
        if self.is_residual:
            arrays.update(residual=np.float64(self.residual), base_gains=self.base_gains, base_starts=self.base_starts)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez(tmp, **arrays, obs_scale=self.obs_scale, action_low=self.action_low, action_high=self.action_high,
                 policy_period=np.int64(self.policy_period), dt=np.float64(self.dt),
                 meta=np.str_(json.dumps(self.meta)))
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> GainPolicy:
        """Read a policy file (or a folder holding ``policy.npz``); :class:`PolicyError` if unusable."""
        path = Path(path)
        if path.is_dir():
            path = path / POLICY_FILE
        if not path.is_file():
            raise PolicyError(f"no policy file at {path}")
        if not zipfile.is_zipfile(path):
            raise PolicyError(f"{path} is not a policy file (an .npz archive written by auvctl train)")
        try:
            _check_member_sizes(path)  # before any is read: a header may claim terabytes
            with np.load(path, allow_pickle=False) as data:
                missing = [k for k in cls.KEYS if k not in data.files]
                if missing:
                    raise PolicyError(f"{path} is not a policy file: it lacks {', '.join(missing)}")
                known = (*cls.KEYS, *cls.RESIDUAL_KEYS, "meta")  # (members of no meaning are never read)
                arrays = {k: data[k] for k in data.files if k in known}
        except PolicyError:
            raise
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
            raise PolicyError(f"{path} is not a readable policy file ({type(exc).__name__}: {exc})") from None
        try:
            if "meta" in arrays and arrays["meta"].size * arrays["meta"].itemsize > MAX_META_BYTES:
                raise ValueError(f"meta is more than {MAX_META_BYTES // 2**20} MB of text")
            meta = json.loads(str(arrays["meta"])) if "meta" in arrays else {}
            if arrays["policy_period"].shape != () or arrays["policy_period"].dtype.kind not in "iu":
                raise TypeError(f"policy_period must be one integer, not {arrays['policy_period'].dtype} "
                                f"of shape {arrays['policy_period'].shape}")
            if arrays["dt"].shape != () or arrays["dt"].dtype.kind not in "iuf":
                raise TypeError(f"dt must be one number, not {arrays['dt'].dtype} of shape {arrays['dt'].shape}")
            if not isinstance(meta, dict):
                raise TypeError(f"meta must be a JSON object, not a {type(meta).__name__}")
            period, dt = int(arrays["policy_period"]), float(arrays["dt"])
            present = [k for k in cls.RESIDUAL_KEYS if k in arrays]
            if present and len(present) != len(cls.RESIDUAL_KEYS):
                raise TypeError(f"a residual policy needs all of {', '.join(cls.RESIDUAL_KEYS)}, not only "
                                f"{', '.join(present)}")
            if present and (arrays["residual"].shape != () or arrays["residual"].dtype.kind != "f"):
                raise TypeError("residual must be one number")
            residual = float(arrays["residual"]) if present else 0.0
            numbers = ("w0", "b0", "w1", "b1", "w2", "b2", "obs_scale", "action_low", "action_high", *present[1:])
            for key in numbers:  # (a string array failed later as a bare ValueError; a complex one was cast)
                if arrays[key].dtype.kind not in "iuf":
                    raise TypeError(f"{key} must hold real numbers, not {arrays[key].dtype}")
        except RecursionError:  # (JSON nested thousands deep: json's parser recurses once per level)
            raise PolicyError(f"{path} has an unreadable meta (JSON nested too deep)") from None
        except (ValueError, TypeError) as exc:
            raise PolicyError(f"{path} has an unreadable member ({exc})") from None
        return cls([arrays[k] for k in ("w0", "b0", "w1", "b1", "w2", "b2")], arrays["obs_scale"],
                   arrays["action_low"], arrays["action_high"], period, dt, meta, residual,
                   arrays.get("base_gains"), arrays.get("base_starts"))


MAX_MEMBER_BYTES = 256 * 2**20  # one array of a policy file: 4096 x 4096 float64 is 128 MB
MAX_META_BYTES = 4 * 2**20


def _check_member_sizes(path: Path) -> None:
    """Every .npy member's header against what the member holds and MAX_MEMBER_BYTES: a crafted
    header claiming terabytes made np.load allocate them (MemoryError) before anything was read."""
    from numpy.lib import format as npy

    with zipfile.ZipFile(path) as archive:
        for info in archive.infolist():
            if not info.filename.endswith(".npy"):
                continue
            with archive.open(info) as member:
                try:
                    version = npy.read_magic(member)
                    read = npy.read_array_header_1_0 if version == (1, 0) else npy.read_array_header_2_0
                    shape, _, dtype = read(member, max_header_size=10_000)
                except (ValueError, TypeError, OSError, EOFError, SyntaxError) as exc:
                    raise PolicyError(f"{path} is not a policy file: member {info.filename} has no array "
                                      f"header ({exc})") from None
            claimed = int(np.prod(shape, dtype=np.float64) * dtype.itemsize)
            if claimed > min(info.file_size, MAX_MEMBER_BYTES):
                raise PolicyError(f"{path} is not a policy file: member {info.filename} claims {claimed:,} bytes "
                                  f"({shape} of {dtype}) but holds {info.file_size:,}")


def _check_policy(p: GainPolicy) -> None:
    shape_rule = f"(an actor {OBS_SIZE} -> H0 -> H1 -> {ACT_SIZE})"
    if len(p.weights) != 6 or p.weights[0].ndim != 2 or p.weights[2].ndim != 2:
        raise PolicyError(f"policy weights are not three dense layers {shape_rule}")
    h0, h1 = p.weights[0].shape[0], p.weights[2].shape[0]
    expected = {"w0": (h0, OBS_SIZE), "b0": (h0,), "w1": (h1, h0), "b1": (h1,), "w2": (ACT_SIZE, h1),
                "b2": (ACT_SIZE,), "obs_scale": (OBS_SIZE,), "action_low": (ACT_SIZE,), "action_high": (ACT_SIZE,)}
    actual = dict(zip(("w0", "b0", "w1", "b1", "w2", "b2"), p.weights, strict=True))
    actual.update(obs_scale=p.obs_scale, action_low=p.action_low, action_high=p.action_high)
    for name, shape in expected.items():
        if actual[name].shape != shape:
            raise PolicyError(f"policy array {name} has shape {actual[name].shape}, expected {shape} {shape_rule}")
        if not np.all(np.isfinite(actual[name])):
            raise PolicyError(f"policy array {name} holds non-finite values")
    if not np.all(p.obs_scale > 0):
        raise PolicyError("policy obs_scale entries must be > 0")
    if not np.all(p.action_high > p.action_low):
        raise PolicyError("policy action_high must exceed action_low in every entry")
    if p.policy_period < 1 or not p.dt > 0:
        raise PolicyError(f"policy period {p.policy_period} and dt {p.dt} must be positive")
    if not (np.isfinite(p.residual) and p.residual >= 0):
        raise PolicyError(f"policy residual {p.residual} must be >= 0")
    if p.is_residual:
        gains, starts = p.base_gains, p.base_starts
        if gains is None or starts is None or gains.ndim != 3 or gains.shape[1:] != (ACT_SIZE, 6) or \
                starts.shape != (gains.shape[0],) or gains.shape[0] < 1:
            raise PolicyError("a residual policy's base_gains must be (K, 6, 6) and base_starts (K,)")
        if not (np.all(np.isfinite(gains)) and np.all(gains >= 0) and starts[0] == 0 and np.all(np.diff(starts) > 0)):
            raise PolicyError("a residual policy's base schedule must be finite gains >= 0 from start times 0 < ...")


# Policies inside the package, by the name ``policy=`` takes: the folder under auvctl/policies.
SHIPPED_POLICIES = {
    "shipped": "diismc",  # the default: a gain schedule (env=schedule, `make policy`)
    "paper_eq26": "paper_eq26",  # trained on Eq. 26 alone as the paper does: a constant at a corner
}


def shipped_policy_path(name: str = "shipped") -> Path:
    """A policy inside the package (``policy=shipped`` or ``policy=paper_eq26``), trained by ``auvctl train``."""
    from importlib import resources

    return Path(str(resources.files("auvctl.policies") / SHIPPED_POLICIES[name] / POLICY_FILE))


Fetch = Callable[[str], Path]  # a runs:/ URI -> a local path (the application's tracking store)


def load_policy(source: str, key: str = "controller.policy", fetch: Fetch | None = None) -> GainPolicy:
    """``shipped``, ``paper_eq26``, ``runs:/<run_id>/<path>`` (through ``fetch``) or a path; an
    unusable one raises :class:`ConfigError` naming ``key``."""
    try:
        if source in SHIPPED_POLICIES:
            path = shipped_policy_path(source)
        elif source.startswith("runs:/"):
            if fetch is None:
                raise PolicyError("a runs:/ URI needs a tracking store to fetch it from: pass fetch= "
                                  "(auvctl's commands pass their store's)")
            path = fetch(source)
        else:
            path = Path(source).expanduser()
        return GainPolicy.load(path)
    except (PolicyError, ArtifactError) as exc:
        raise ConfigError(key, source, str(exc)) from None
