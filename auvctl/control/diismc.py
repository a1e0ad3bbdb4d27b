"""DIISMC: IISMC whose six parameters a trained policy sets online (spec 6 and 9).

Every ``policy_period`` control steps the policy reads the observation of Eq. 25 (36 values,
from the *measured* state, scaled to order one) and returns an action in [-1, 1]^6, mapped
onto Table 3's ranges as the gains (lam1, mu, xi, lam, beta, a) of the next period, shared
by the six DOFs. The integral state z of the law persists across gain changes.

Observation (Eq. 25) at sample k, after the policy period k - p ... k (h = p dt):

    [e, e_dot, int_{t-h}^t e, int_{t-h}^t e_dot, e(t-h), e_dot(t-h)] / scales

e the pose error (angles wrapped), e_dot = J(eta) nu - eta_d_dot; int e by the trapezoid rule
over the period's samples, int e_dot = e(t) - e(t-h) exactly; at the start e(-h) = e(0) and
e_dot(-h) = e_dot(0). Scales: e by ``obs_scale_e``, e_dot by ``obs_scale_e_dot``, the
integrals by the same times h. The training environment (:mod:`auvctl.rl.env`) and this
controller compute it with the same kernel.

The policy is a small numpy MLP (:class:`GainPolicy`, saved as one ``.npz``): evaluating it
needs neither torch nor pickle.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from auvctl.control.sliding_mode import BETA, IISMC, LAM, LAM1, MU, POWER, XI
from auvctl.control.tracking_error import tracking_errors_into
from auvctl.errors import ConfigError
from auvctl.scenario.trajectory import HelixParams, helix_reference_into
from auvctl.vehicle.kinematics import N_TRIG, euler_trig_into

ACTION_ROWS = (LAM1, MU, XI, LAM, BETA, POWER)  # gain rows in the order of the action vector
ACTION_NAMES = ("lam1", "mu", "xi", "lam", "beta", "a")
OBS_SIZE = 36
ACT_SIZE = 6
POLICY_FILE = "policy.npz"


def observation_scale(scale_e: np.ndarray, scale_e_dot: np.ndarray, h: float) -> np.ndarray:
    """The 36 divisors of Eq. 25's blocks [e, e_dot, int e, int e_dot, e(t-h), e_dot(t-h)]."""
    se, sd = np.asarray(scale_e, dtype=np.float64), np.asarray(scale_e_dot, dtype=np.float64)
    return np.concatenate([se, sd, se * h, sd * h, se, sd])


def gains_from_action(action: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """lo + (a + 1)(hi - lo) / 2 for a clipped to [-1, 1]; works on (6,) and (B, 6)."""
    a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    return low + (a + 1.0) * (high - low) / 2.0


# --- Eq. 25, compiled ---------------------------------------------------------------------


@njit(cache=True)
def _measured_errors(k: int, dt: float, x: np.ndarray, sensor: np.ndarray, helix: HelixParams,
                     e: np.ndarray, e_dot: np.ndarray) -> None:
    """e and e_dot at sample k from the measured state x + sensor[k] (sensor may have no samples)."""
    meas = x.copy()
    if sensor.shape[0] > 0:
        meas += sensor[k]
    eta_d, eta_d_dot, eta_d_ddot, e_nu, trig = np.empty(6), np.empty(6), np.empty(6), np.empty(6), np.empty(N_TRIG)
    helix_reference_into(k * dt, helix, eta_d, eta_d_dot, eta_d_ddot)
    euler_trig_into(meas[:6], trig)
    tracking_errors_into(meas[:6], meas[6:], eta_d, eta_d_dot, trig, e, e_dot, e_nu)


@njit(cache=True)
def tuning_observations_into(
    first: bool, k0: int, k1: int, dt: float, h: float, x: np.ndarray, eta_trace: np.ndarray, nu_trace: np.ndarray,
    sensor: np.ndarray, helix: HelixParams, running: np.ndarray, scale: np.ndarray,
    e_prev: np.ndarray, e_dot_prev: np.ndarray, obs: np.ndarray,
) -> None:
    """Eq. 25 for every member b at sample k1 (state x[b]) after the period k0 ... k1.

    ``first``: the initial observation (k0 = k1), with e(-h) = e(0) (h: one policy period). ``e_prev``/``e_dot_prev``
    (B, 6) hold the values at k0 and are advanced to k1. The window's inner samples come from
    the traces (B, N + 1, 6), which must be recorded when k1 - k0 > 1. Stopped members get 0.
    """
    e, e_dot, e_mid, de_mid = np.empty(6), np.empty(6), np.empty(6), np.empty(6)
    xk = np.empty(12)
    for b in range(x.shape[0]):
        if not running[b]:
            obs[b, :] = 0.0
            continue
        sens = sensor[b]
        _measured_errors(k1, dt, x[b], sens, helix, e, e_dot)
        if first:
            e_prev[b, :] = e
            e_dot_prev[b, :] = e_dot
        # int e over the window: trapezoid over k0 ... k1 (first: h e(0), the constant e(0) over h)
        int_e = 0.5 * (e_prev[b] + e)
        for k in range(k0 + 1, k1):
            xk[:6] = eta_trace[b, k]
            xk[6:] = nu_trace[b, k]
            _measured_errors(k, dt, xk, sens, helix, e_mid, de_mid)
            int_e += e_mid
        for i in range(6):
            obs[b, i] = e[i] / scale[i]
            obs[b, 6 + i] = e_dot[i] / scale[6 + i]
            obs[b, 12 + i] = (h * e[i] if first else int_e[i] * dt) / scale[12 + i]
            obs[b, 18 + i] = (e[i] - e_prev[b, i]) / scale[18 + i]
            obs[b, 24 + i] = e_prev[b, i] / scale[24 + i]
            obs[b, 30 + i] = e_dot_prev[b, i] / scale[30 + i]
        e_prev[b, :] = e
        e_dot_prev[b, :] = e_dot


# --- the policy ---------------------------------------------------------------------------


class PolicyError(ValueError):
    """A policy file that cannot be used: missing, corrupt, or of the wrong shape."""


class GainPolicy:
    """The trained actor (36 -> H0 -> H1 -> 6, ReLU, tanh) with what it was trained against:
    the observation scales, the action ranges, the policy period and the time step."""

    KEYS = ("w0", "b0", "w1", "b1", "w2", "b2", "obs_scale", "action_low", "action_high", "policy_period", "dt")

    def __init__(self, weights: list[np.ndarray], obs_scale: np.ndarray, action_low: np.ndarray,
                 action_high: np.ndarray, policy_period: int, dt: float, meta: dict[str, Any] | None = None):
        self.weights = [np.asarray(w, dtype=np.float64) for w in weights]
        self.obs_scale = np.asarray(obs_scale, dtype=np.float64)
        self.action_low = np.asarray(action_low, dtype=np.float64)
        self.action_high = np.asarray(action_high, dtype=np.float64)
        self.policy_period = int(policy_period)
        self.dt = float(dt)
        self.meta = dict(meta or {})
        _check_policy(self)

    @classmethod
    def from_actor(cls, actor: Any, env: Any, dt: float, meta: dict[str, Any] | None = None) -> GainPolicy:
        """From a torch :class:`~auvctl.rl.ddpg.Actor` and the env config it was trained with."""
        linear = [m for m in actor.net if hasattr(m, "weight")]
        weights = []
        for layer in linear:
            weights += [layer.weight.detach().cpu().numpy(), layer.bias.detach().cpu().numpy()]
        scale = observation_scale(env.obs_scale_e, env.obs_scale_e_dot, env.policy_period * dt)
        return cls(weights, scale, env.action_low, env.action_high, env.policy_period, dt, meta)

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
            with np.load(path, allow_pickle=False) as data:
                missing = [k for k in cls.KEYS if k not in data.files]
                if missing:
                    raise PolicyError(f"{path} is not a policy file: it lacks {', '.join(missing)}")
                arrays = {k: data[k] for k in data.files}
        except PolicyError:
            raise
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
            raise PolicyError(f"{path} is not a readable policy file ({type(exc).__name__}: {exc})") from None
        try:
            meta = json.loads(str(arrays["meta"])) if "meta" in arrays else {}
            period, dt = int(arrays["policy_period"]), float(arrays["dt"])
        except (ValueError, TypeError) as exc:
            raise PolicyError(f"{path} has an unreadable policy_period, dt or meta ({exc})") from None
        return cls([arrays[k] for k in ("w0", "b0", "w1", "b1", "w2", "b2")], arrays["obs_scale"],
                   arrays["action_low"], arrays["action_high"], period, dt, meta)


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


# Policies inside the package, by the name ``policy=`` takes: the folder under auvctl/policies.
SHIPPED_POLICIES = {
    "shipped": "diismc",  # the default: a gain schedule (env=schedule, `make policy`)
    "paper_eq26": "paper_eq26",  # trained on Eq. 26 alone as the paper does: a constant at a corner
}


def shipped_policy_path(name: str = "shipped") -> Path:
    """A policy inside the package (``policy=shipped`` or ``policy=paper_eq26``), trained by ``auvctl train``."""
    from importlib import resources

    return Path(str(resources.files("auvctl.policies") / SHIPPED_POLICIES[name] / POLICY_FILE))


def load_policy(source: str, key: str = "controller.policy") -> GainPolicy:
    """``shipped``, ``paper_eq26``, ``runs:/<run_id>/<path>`` (fetched from the tracking store) or a path;
    an unusable one raises :class:`ConfigError` naming ``key``."""
    try:
        if source in SHIPPED_POLICIES:
            path = shipped_policy_path(source)
        elif source.startswith("runs:/"):
            from auvctl.tracking import download_artifacts

            path = download_artifacts(source)
        else:
            path = Path(source).expanduser()
        return GainPolicy.load(path)
    except PolicyError as exc:
        raise ConfigError(key, source, str(exc)) from None


# --- the controller -----------------------------------------------------------------------


class DIISMC(IISMC):
    """IISMC with its gains from a :class:`GainPolicy` every ``policy.policy_period`` steps.

    The simulator runs it on the compiled path (``auvctl.sim.runner``); :meth:`command` is the
    same law step by step in Python (the reference implementation the tests compare with).
    """

    def __init__(self, policy: GainPolicy, model, dt: float, boundary_layer: float = 1.0, **kwargs: Any) -> None:
        if abs(policy.dt - dt) > 1e-12:
            raise ConfigError("controller.policy", policy.meta.get("source", "policy"),
                              f"was trained at dt = {policy.dt} s; this scenario's sim.dt is {dt} s")
        mid = gains_from_action(np.zeros(ACT_SIZE), policy.action_low, policy.action_high)
        lam1, mu, xi, lam, beta, a = mid  # placeholders: the first policy step sets them
        super().__init__(model, dt, lam1=lam1, mu=mu, xi=xi, lam=lam, beta=beta, a=a, boundary_layer=boundary_layer,
                         **kwargs)
        self.policy = policy
        self.period = policy.policy_period
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._step = 0
        self._e_prev = np.zeros((1, 6))
        self._e_dot_prev = np.zeros((1, 6))
        self._window: list[np.ndarray] = []

    def command(self, t: float, eta: np.ndarray, nu: np.ndarray, ref) -> np.ndarray:
        e, e_dot = _errors_of(eta, nu, ref)
        if self._step % self.period == 0:
            obs = self._observation(e, e_dot)
            self.set_gains(self.policy.gains(obs))
            self._window = []
        self._window.append(e)
        self._step += 1
        return super().command(t, eta, nu, ref)

    def set_gains(self, gains: np.ndarray) -> None:
        for row, value in zip(ACTION_ROWS, gains, strict=True):
            self.gains[row, :] = value

    def _observation(self, e: np.ndarray, e_dot: np.ndarray) -> np.ndarray:
        s, h = self.policy.obs_scale, self.period * self.dt
        if self._step == 0:
            e_prev, e_dot_prev, int_e = e, e_dot, h * e
        else:
            e_prev, e_dot_prev = self._e_prev[0].copy(), self._e_dot_prev[0].copy()
            samples = np.stack([*self._window, e])
            int_e = 0.5 * self.dt * np.sum(samples[1:] + samples[:-1], axis=0)
        self._e_prev[0], self._e_dot_prev[0] = e, e_dot
        return np.concatenate([e, e_dot, int_e, e - e_prev, e_prev, e_dot_prev]) / s


def _errors_of(eta: np.ndarray, nu: np.ndarray, ref) -> tuple[np.ndarray, np.ndarray]:
    trig = np.empty(N_TRIG)
    e, e_dot, e_nu = np.empty(6), np.empty(6), np.empty(6)
    eta = np.ascontiguousarray(eta, dtype=np.float64)
    euler_trig_into(eta, trig)
    tracking_errors_into(eta, np.ascontiguousarray(nu, dtype=np.float64), ref.eta_d, ref.eta_d_dot, trig, e, e_dot,
                         e_nu)
    return e, e_dot
