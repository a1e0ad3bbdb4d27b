"""The library's configuration: the vehicle, the task, the disturbance and noise, the timing, the
controllers and the learner (OmegaConf structured configs), with their value rules. The library
(vehicle, scenario, control, sim, rl) imports this and :mod:`auvctl.config.rules` only;
what runs them (stores, figures, executors, searches) is :mod:`auvctl.config.app`'s.

The YAML under ``conf/`` owns the paper's numbers (Table 1 training, Table 2 vehicle, Table 3
gains and ranges, Eqs. 27-28, Sec. 4's timing): a field holding one has no default here
(``MISSING``, ``???``), so a config that does not come from a YAML option, or an option that
forgets one, fails naming the key. What stays as a default is neutral (no disturbance, no noise,
no randomization, the start at rest) or a generic setting (switching, limits, bookkeeping).
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from omegaconf import MISSING

from auvctl.config.rules import (
    MISSING_RULE,
    RECORDED_SAMPLE_BYTES,
    TRANSITION_BYTES,
    Violation,
    check_list,
    check_positive,
    check_vector,
    missing_fields,
    too_big,
    validate,
    vector,
)
from auvctl.errors import ConfigError
from auvctl.options import GAIN_NAMES, Compensation, Switching

if TYPE_CHECKING:
    from auvctl.vehicle import AUV

@dataclass
class InertiaConfig:
    """Moments and products of inertia about the centre of gravity [kg m^2] (Table 2)."""

    ixx: float = MISSING
    iyy: float = MISSING
    izz: float = MISSING
    ixy: float = MISSING
    iyz: float = MISSING
    ixz: float = MISSING

    def matrix(self) -> np.ndarray:
        """I_g, the products of inertia entering with a minus sign (model.md §1.3)."""
        return np.array([[self.ixx, -self.ixy, -self.ixz],
                         [-self.ixy, self.iyy, -self.iyz],
                         [-self.ixz, -self.iyz, self.izz]], dtype=np.float64)

    def check(self) -> Iterator[Violation]:
        found = list(check_positive(self, "ixx", "iyy", "izz"))
        for name in ("ixy", "iyz", "ixz"):
            if not math.isfinite(getattr(self, name)):
                found.append((name, getattr(self, name), "must be finite"))
        yield from found
        if not found and not np.all(np.linalg.eigvalsh(self.matrix()) > 0):
            entries = {k: getattr(self, k) for k in ("ixx", "iyy", "izz", "ixy", "iyz", "ixz")}
            yield "", entries, "the inertia matrix I_g must be positive definite"


@dataclass
class ThrusterConfig:
    """Six-thruster layout of model.md §2; alpha and the arms are assumptions (the paper gives none)."""

    alpha_deg: float = MISSING  # tilt of T1, T2, T5, T6 from the body z-axis
    l1: float = MISSING  # lateral arm of the tilted thrusters [m]
    l2: float = MISSING  # longitudinal arm of the tilted thrusters [m]
    l4: float = MISSING  # lateral arm of T3, T4 [m]
    full_geometry: bool = False  # keep the tilted thrusters' yaw moment the paper's matrix drops
    max_thrust: float | None = None  # per-thruster saturation [N]; null = off (the paper)

    def check(self) -> Iterator[Violation]:
        if not 0.0 < self.alpha_deg < 90.0:
            yield "alpha_deg", self.alpha_deg, "must be in (0, 90) degrees (T_p is singular otherwise)"
        yield from check_positive(self, "l1", "l2", "l4")
        if self.max_thrust is not None and not (math.isfinite(self.max_thrust) and self.max_thrust > 0):
            yield "max_thrust", self.max_thrust, "must be > 0 or null (no saturation)"


@dataclass
class VehicleConfig:
    """Rigid body, hydrodynamics and thrusters (model.md §1-2); all magnitudes positive, SI units."""

    name: str = MISSING
    mass: float = MISSING  # [kg]
    gravity: float = MISSING  # [m/s^2]
    rho: float = MISSING  # water density [kg/m^3]
    volume: float = MISSING  # displaced volume Delta [m^3]
    inertia: InertiaConfig = field(default_factory=InertiaConfig)
    # no neutral centre: a vehicle that leaves r_b out is not one whose buoyancy acts at the origin
    r_g: list[float] = MISSING  # centre of gravity [m]
    r_b: list[float] = MISSING  # centre of buoyancy [m]
    added_mass: list[float] = MISSING  # magnitudes X_u_dot ... N_r_dot
    linear_damping: list[float] = MISSING  # X_u ... N_r
    quadratic_damping: list[float] = MISSING  # X_uu ... N_rr
    size: list[float] = MISSING  # L x W x H [m], for figures
    thrusters: ThrusterConfig = field(default_factory=ThrusterConfig)

    def check(self) -> Iterator[Violation]:
        found = list(check_positive(self, "mass", "gravity", "rho", "volume"))
        for name in ("r_g", "r_b"):
            found += check_list(name, getattr(self, name), 3, "must be finite", lambda a: True)
        for name in ("added_mass", "linear_damping", "quadratic_damping"):
            found += check_list(name, getattr(self, name), 6, "entries must be >= 0 (magnitudes)", lambda a: a >= 0)
        found += check_list("size", self.size, 3, "entries must be > 0", lambda a: a > 0)
        yield from found
        # The assembled model is only meaningful once every part of it is valid.
        parts = (self.inertia, self.thrusters)
        if not found and not any(missing_fields(part) or any(True for _ in part.check()) for part in parts):
            yield from self._check_assembled()

    def _value(self, name: str) -> Any:
        if name == "inertia":
            return {k: getattr(self.inertia, k) for k in ("ixx", "iyy", "izz")}
        return getattr(self, name)

    def _magnitude(self, name: str) -> float:
        value = self._value(name)
        numbers = list(value.values()) if isinstance(value, dict) else value
        return float(np.max(np.abs(np.asarray(numbers, dtype=np.float64))))

    def _check_assembled(self) -> Iterator[Violation]:
        """Rules on the assembled model: M positive definite, saturation above what hover needs."""
        from auvctl.vehicle import AUV

        with np.errstate(all="ignore"):  # (an overflow is this rule's answer, not a RuntimeWarning)
            auv = AUV(self)
            hover = auv.hover_thrust()
        overflow = [(("mass", "gravity"), "the weight m g", auv.weight),
                    (("rho", "gravity", "volume"), "the buoyancy rho g Delta", auv.buoyancy),
                    (("mass", "r_g", "inertia", "added_mass"), "the mass matrix M = M_RB + M_A or its inverse",
                     np.concatenate([auv.model.mass_matrix.ravel(), auv.model.mass_matrix_inv.ravel()])),
                    (("mass", "gravity", "rho", "volume", "r_g", "r_b"), "the hover thrust T_p^-1 g(0)", hover)]
        for factors, what, numbers in overflow:
            if not np.all(np.isfinite(numbers)):
                name = max(factors, key=lambda f: self._magnitude(f))  # (the factor that overflowed it)
                yield name, self._value(name), f"{what} overflows: it must stay a finite number"
                return
        if not np.all(np.linalg.eigvalsh(auv.mass_matrix()) > 0):
            yield "added_mass", self.added_mass, "the mass matrix M = M_RB + M_A must be positive definite"
        limit = self.thrusters.max_thrust
        if limit is not None and np.max(np.abs(hover)) > limit:
            yield ("thrusters.max_thrust", limit,
                   f"must be at least {np.max(np.abs(hover)):.2f} N, what a thruster needs to hover")


@dataclass
class HelixConfig:
    """The helix of Eq. 27 (model.md §3)."""

    radius: float = MISSING  # R [m]
    period: float = MISSING  # T2 [s]
    sink_rate: float = MISSING  # v_z [m/s], positive = descending (NED)

    def check(self) -> Iterator[Violation]:
        yield from check_positive(self, "radius", "period")
        if not math.isfinite(self.sink_rate):
            yield "sink_rate", self.sink_rate, "must be finite"


@dataclass
class DisturbanceConfig:
    """tau_d,i = bias_i + sin_amplitude_i sin(sin_frequency_i t) + cos_amplitude_i cos(cos_frequency_i t) (Eq. 28).

    The defaults are no disturbance (a true neutral); disturbance=paper gives Eq. 28's numbers."""

    name: str = "none"
    bias: list[float] = field(default_factory=lambda: [0.0] * 6)
    sin_amplitude: list[float] = field(default_factory=lambda: [0.0] * 6)
    sin_frequency: list[float] = field(default_factory=lambda: [0.0] * 6)
    cos_amplitude: list[float] = field(default_factory=lambda: [0.0] * 6)
    cos_frequency: list[float] = field(default_factory=lambda: [0.0] * 6)

    def check(self) -> Iterator[Violation]:
        for f in ("bias", "sin_amplitude", "sin_frequency", "cos_amplitude", "cos_frequency"):
            yield from check_list(f, getattr(self, f), 6, "must be finite", lambda a: True)


@dataclass
class NoiseConfig:
    """Gaussian noise (model.md §4): on the measured [eta, nu] (12 channels) and added to tau_d (6)."""

    std: Any = 0.0  # sensor noise std, a number or 12 numbers (noise=paper: ours, the paper gives no size)
    process_std: Any = 0.0  # process noise std on tau_d [N, N m], a number or 6 numbers

    def check(self) -> Iterator[Violation]:
        yield from check_vector("std", self.std, 12, "must be >= 0", lambda a: a >= 0)
        yield from check_vector("process_std", self.process_std, 6, "must be >= 0", lambda a: a >= 0)


def _check_gains(obj: Any, positive: tuple[str, ...], non_negative: tuple[str, ...] = ()) -> Iterator[Violation]:
    for name in positive:
        yield from check_vector(name, getattr(obj, name), 6, "must be > 0", lambda a: a > 0)
    for name in non_negative:
        yield from check_vector(name, getattr(obj, name), 6, "must be >= 0", lambda a: a >= 0)


# A gain's value rule by name (the searched and scheduled gains of the integral law).
GAIN_RULES = {"lam1": ("must be > 0", lambda a: a > 0), "mu": ("must be >= 0", lambda a: a >= 0),
              "xi": ("must be > 0", lambda a: a > 0), "lam": ("must be > 0", lambda a: a > 0),
              "beta": ("must be > 0", lambda a: a > 0), "a": ("must be in (0, 1)", lambda a: (a > 0) & (a < 1))}


def _check_phases(phases: Any, gains: tuple[str, ...]) -> Iterator[Violation]:
    """controller.phases (model.md §6.8): a list of ``{at: t, <gain>: value, ...}``, start times
    > 0 and increasing, each naming gains of this law (a number or 6) with their rules."""
    if not isinstance(phases, (list, tuple)):
        yield "phases", phases, "must be a list of phases {at: <start time s>, <gain>: <value>, ...}"
        return
    before = 0.0
    for i, phase in enumerate(phases):
        key = f"phases[{i}]"
        if not isinstance(phase, Mapping) or "at" not in phase:
            yield key, phase, "must be a mapping {at: <start time s>, <gain>: <value>, ...}"
            continue
        at = phase["at"]
        if isinstance(at, bool) or not isinstance(at, (int, float)) or not math.isfinite(at) or at <= before:
            rule = "must be a start time > 0 s" if i == 0 else f"must be later than phase {i - 1}'s ({before} s)"
            yield f"{key}.at", at, rule
            return
        before = float(at)
        for name, value in phase.items():
            if name == "at":
                continue
            if name not in gains:
                yield f"{key}.{name}", value, f"is not a scheduled gain of this law ({', '.join(gains)})"
            else:
                yield from check_vector(f"{key}.{name}", value, 6, *GAIN_RULES[name])


def phase_timing_rules(key: str, node: Any, duration: float) -> Iterator[Violation]:
    """Every phase of the controller at ``key`` starts within the run (before sim.duration)."""
    for i, phase in enumerate(getattr(node, "phases", None) or []):
        at = phase.get("at") if isinstance(phase, Mapping) else None
        if isinstance(at, (int, float)) and at >= duration:
            yield (f"{key}.phases[{i}].at", at, f"must be before the run's end (sim.duration={duration} s): "
                   "a phase that never starts")


@dataclass
class SMCConfig:
    """Sliding mode control, constant-rate reaching law (gains: controller/smc.yaml, Table 3)."""

    name: str = "smc"
    lam1: Any = MISSING
    xi: Any = MISSING
    lam: Any = MISSING
    switching: Switching = Switching.sign
    width: float = 0.1  # boundary width w of sat(s / w) and tanh(s / w)
    compensation: Compensation = Compensation.feedforward
    observer_time_constant: Any = MISSING  # T [s], 1 or 6 (controller/*.yaml: ours, model.md §6.6)
    model: VehicleConfig | None = None  # the controller's own vehicle model; null = the plant's
    phases: list[Any] = field(default_factory=list)  # later gain phases [{at: t, lam1: ...}, ...] (model.md §6.8)

    def check(self) -> Iterator[Violation]:
        yield from _check_gains(self, ("lam1", "xi", "lam", "observer_time_constant"))
        yield from check_positive(self, "width")
        yield from _check_phases(self.phases, ("lam1", "xi", "lam"))


@dataclass
class IntegralLawOptions:
    """What IISMC and DIISMC share besides the six parameters (lam1, mu, xi, lam, beta, a)."""

    boundary_layer: Any = MISSING  # Phi of Eq. 13
    switching: Switching = Switching.sign
    width: float = 0.1
    compensation: Compensation = Compensation.feedforward
    observer_time_constant: Any = MISSING  # T [s], 1 or 6 (controller/*.yaml: ours, model.md §6.6)
    model: VehicleConfig | None = None

    def check(self) -> Iterator[Violation]:
        yield from _check_gains(self, ("boundary_layer", "observer_time_constant"), ())
        yield from check_positive(self, "width")


@dataclass
class IISMCConfig(IntegralLawOptions):
    """Improved integral SMC (gains: controller/iismc.yaml, Table 3)."""

    name: str = "iismc"
    lam1: Any = MISSING
    mu: Any = MISSING
    xi: Any = MISSING
    lam: Any = MISSING
    beta: Any = MISSING
    a: Any = MISSING
    phases: list[Any] = field(default_factory=list)  # later gain phases [{at: t, lam1: ...}, ...] (model.md §6.8)

    def check(self) -> Iterator[Violation]:
        yield from super().check()
        yield from _check_gains(self, ("lam1", "xi", "lam", "beta"), ("mu",))
        yield from check_vector("a", self.a, 6, "must be in (0, 1)", lambda v: (v > 0) & (v < 1))
        yield from _check_phases(self.phases, GAIN_NAMES)


@dataclass
class DIISMCConfig(IntegralLawOptions):
    """IISMC whose (lam1, mu, xi, lam, beta, a) a trained policy sets online (model.md §7).

    ``policy``: ``shipped`` (the policy inside the package, trained by ``auvctl train`` at the
    paper's scale), ``runs:/<run_id>/policy`` (a training run's artifact) or a file path."""

    name: str = "diismc"
    policy: str = "shipped"

    def check(self) -> Iterator[Violation]:
        yield from super().check()
        if not self.policy:
            yield "policy", self.policy, "must be 'shipped', 'paper_eq26', runs:/<run_id>/policy or a path"


# A user's controller (docs/extending.md): a composed mapping whose `_target_` names a Controller
# subclass or a function returning one. No schema of ours types its keys: they are the target's
# parameters, checked against its signature when it is built (auvctl.control.user).
TARGET_KEY = "_target_"
ENGINE_ARGUMENTS = ("model", "dt", "disturbance")  # what auvctl passes the target, where its signature names them
_DOTTED_PATH = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)+")


def is_user_controller(node: Any) -> bool:
    """A controller config that names its class by ``_target_`` (a mapping: no schema types it)."""
    return isinstance(node, Mapping) and TARGET_KEY in node


def controller_name(node: Any) -> str:
    """A controller config's label: its ``name``; a user's without one, its target's last part."""
    if is_user_controller(node):
        return str(node.get("name") or str(node[TARGET_KEY]).rpartition(".")[2])
    return node.name


# A controller's name makes run names, metric keys (MLflow: at most 250 characters), figure
# labels and file names: short, and nothing a path or a metric key would misread
LABEL = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}")
LABEL_RULE = "must be 1-64 letters, digits, '_', '.' or '-' (it names runs, metrics and files)"


def controller_rules(key: str, node: Any) -> Iterator[Violation]:
    """What the controller config at ``key`` must be besides its schema's own rules: an option of
    the controller group, or a user's whose ``_target_`` is a dotted path and which leaves dt and
    the disturbance to auvctl; a name that is a LABEL."""
    if dataclasses.is_dataclass(node):
        name = getattr(node, "name", None)
        if isinstance(name, str) and not LABEL.fullmatch(name):
            yield f"{key}.name", name if len(name) <= 80 else f"{name[:60]}... ({len(name):,} characters)", LABEL_RULE
        return
    if not is_user_controller(node):
        yield (key, dict(node) if isinstance(node, Mapping) else node,
               "must be an option of the controller group (smc, iismc, diismc, or a file of your own) "
               "or name a Controller by _target_ (docs/extending.md)")
        return
    target = node[TARGET_KEY]
    if not (isinstance(target, str) and _DOTTED_PATH.fullmatch(target)):
        yield (f"{key}.{TARGET_KEY}", target,
               "must be a dotted path module.Name to a Controller subclass or a function returning one")
    name = node.get("name")
    if name is not None and not (isinstance(name, str) and LABEL.fullmatch(name)):
        shown = name if not isinstance(name, str) or len(name) <= 80 else f"{name[:60]}... ({len(name):,} characters)"
        yield f"{key}.name", shown, f"{LABEL_RULE}; or left out: the option's file name"
    for provided in ("dt", "disturbance"):
        if provided in node:
            yield (f"{key}.{provided}", node[provided],
                   "is passed by auvctl (sim.dt and the scenario's disturbance): remove it from the config")
    model = node.get("model")
    if model is not None and not isinstance(model, (Mapping, VehicleConfig)):
        yield (f"{key}.model", model,
               "must be a vehicle config (e.g. +vehicle@controller.model=paper) or null (the plant's)")


@dataclass
class SimConfig:
    """Fixed-step simulation and its divergence limits (model.md §9)."""

    dt: float = MISSING  # Ts [s] (sim/eval.yaml: Sec. 4's 0.01 s)
    duration: float = MISSING  # [s] (sim/eval.yaml 20 s, sim/train.yaml 10 s: Sec. 4)
    pitch_limit_deg: float = 85.0  # |theta| at which the episode stops as diverged
    position_limit: float = 5.0  # position-error norm [m] at which it stops as diverged
    eta0: list[float] = field(default_factory=lambda: [0.0] * 6)
    nu0: list[float] = field(default_factory=lambda: [0.0] * 6)
    # Randomized start: each seed's initial state is eta0 + U(-eta0_spread, eta0_spread) and
    # nu0 + U(-nu0_spread, nu0_spread), drawn from the seed (a stream of its own, apart from
    # the noise's); all zero = every seed starts at eta0, nu0 (the paper).
    eta0_spread: list[float] = field(default_factory=lambda: [0.0] * 6)
    nu0_spread: list[float] = field(default_factory=lambda: [0.0] * 6)

    @property
    def n_steps(self) -> int:
        return int(round(self.duration / self.dt))

    def check(self) -> Iterator[Violation]:
        if not 0.0 < self.dt <= 0.1:
            yield "dt", self.dt, "must be in (0, 0.1] s"
        elif not (math.isfinite(self.duration) and self.duration > 0):
            infinite = self.duration > 0 or math.isnan(self.duration)
            yield "duration", self.duration, "must be finite (> 0)" if infinite else "must be > 0"
        elif not math.isfinite(self.duration / self.dt):  # (n_steps would raise OverflowError)
            yield ("duration" if self.duration > 20 else "dt", self.duration if self.duration > 20 else self.dt,
                   "duration / dt steps overflow a float: a recorded episode would not fit any machine")
        elif abs(self.duration / self.dt - self.n_steps) > 1e-6 * max(1, self.n_steps):
            yield "duration", self.duration, f"must be a whole number of steps dt={self.dt}"
        elif (rule := too_big(self.n_steps * RECORDED_SAMPLE_BYTES)) is not None:  # before any allocation
            yield ("duration" if self.duration > 20 else "dt", self.duration if self.duration > 20 else self.dt,
                   f"{self.n_steps:,} steps: a recorded episode {rule}" if self.n_steps < 10**15
                   else f"{self.n_steps:.3g} steps: a recorded episode {rule}")
        if not 0.0 < self.pitch_limit_deg < 90.0:
            yield "pitch_limit_deg", self.pitch_limit_deg, "must be in (0, 90) degrees"
        yield from check_positive(self, "position_limit")
        # (an angle past a turn is one a reader wraps; past ~1e15 rad it has no digits left)
        yield from check_list("eta0", self.eta0, 6,
                               "must be finite, its angles (phi, theta, psi) in [-2 pi, 2 pi] rad",
                               lambda a: np.abs(a[3:]) <= 2 * math.pi)
        yield from check_list("nu0", self.nu0, 6, "must be finite", lambda a: True)
        yield from check_list("eta0_spread", self.eta0_spread, 6, "entries must be >= 0, its angles' <= 2 pi rad",
                               lambda a: (a >= 0) & ((np.arange(6) < 3) | (a <= 2 * math.pi)))
        yield from check_list("nu0_spread", self.nu0_spread, 6, "entries must be >= 0", lambda a: a >= 0)


DEFAULT_TRANSIENT_S = 2.0  # [s] eval.transient_s when null


@dataclass
class RewardConfig:
    """Eq. 26 with the printed conditions corrected (model.md §8.2), minus the costs of what the gains
    do to the thrusters, per policy step:

        r = sum_i r_i(e_i) + k t - penalty Omega - chattering * sum_k |u_p[k] - u_p[k-1]|
            - effort_net * sum_k ||tau_k - g(eta_k)||^2 Ts - gain_rate * sum_j |a_j - a_j,prev|

    with r_i = 1 / (|e_i| + iota) where |e_i| < chi_i, else -kappa |e_i|, over the 12 reported
    channels at the end of the policy step; the sums over the control steps of that policy step
    (the same chattering and net effort that Table 4's metrics add up over an episode), and the
    action change in action units ([-1, 1] per gain). A weight of 0 turns a term off. The paper
    gives no values; env/reward=paper (Eq. 26 alone) and env/reward=tradeoff are ours."""

    chi: Any = MISSING  # a number or 12 thresholds
    kappa: float = MISSING
    iota: float = MISSING
    time_bonus: float = MISSING  # k [1/s]
    penalty: float = MISSING  # for Omega = 1: an error left its limit or the plant diverged (Eq. 26: 1000)
    chattering: float = 0.0  # per newton of |u_p[k] - u_p[k-1]| summed over the thrusters
    effort_net: float = 0.0  # per N^2 s of the thrust net of the hover wrench
    gain_rate: float = 0.0  # per unit of |a_t - a_{t-1}| summed over the six actions

    def check(self) -> Iterator[Violation]:
        yield from check_vector("chi", self.chi, 12, "must be > 0", lambda a: a > 0)
        yield from check_positive(self, "iota")
        for name in ("kappa", "time_bonus", "penalty", "chattering", "effort_net", "gain_rate"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                yield name, getattr(self, name), "must be >= 0 (a weight; 0 = off)"


@dataclass
class DomainRandomization:
    """Training episodes that differ in more than their noise draw (the start is sim.eta0_spread
    and sim.nu0_spread, drawn per episode as per evaluation seed)."""

    noise_scale: list[float] = field(default_factory=lambda: [1.0, 1.0])  # [low, high]: x noise.std, process_std

    def check(self) -> Iterator[Violation]:
        bounds = self.noise_scale
        if (len(bounds) != 2 or not all(isinstance(b, (int, float)) and math.isfinite(b) for b in bounds)
                or not 0 <= bounds[0] <= bounds[1]):
            yield "noise_scale", bounds, "must be [low, high] with 0 <= low <= high"


@dataclass
class EnvConfig:
    """The DIISMC tuning environment (model.md §8.1): observation Eq. 25, action onto Table 3's ranges."""

    policy_period: int = 1  # control steps per policy step (h = policy_period * dt)
    # the ranges the action maps onto, in the action order lam1, mu, xi, lam, beta, a (env/paper.yaml: Table 3's)
    action_low: list[float] = MISSING
    action_high: list[float] = MISSING
    error_limits: list[float] = MISSING  # |e| pose
    obs_scale_e: list[float] = MISSING  # [m, rad]
    obs_scale_e_dot: list[float] = MISSING  # [m/s, rad/s]
    reward: RewardConfig = field(default_factory=RewardConfig)
    randomize: DomainRandomization = field(default_factory=DomainRandomization)
    # > 0: the action is a residual on the controller's own open-loop schedule (its gains and
    # phases), each parameter times exp(residual a); 0: onto [action_low, action_high] (model.md §7.3)
    residual: float = 0.0

    def check(self) -> Iterator[Violation]:
        if not (isinstance(self.residual, (int, float)) and math.isfinite(self.residual) and 0 <= self.residual <= 5):
            yield "residual", self.residual, "must be a log-range in [0, 5] (0: no residual; ln 2 = 0.69: x0.5 to x2)"
        if isinstance(self.policy_period, bool) or not (isinstance(self.policy_period, int)
                                                        and self.policy_period >= 1):
            yield "policy_period", self.policy_period, "must be a whole number of control steps >= 1"
        yield from check_list("action_low", self.action_low, 6, "must be finite", lambda a: True)
        yield from check_list("action_high", self.action_high, 6, "must be finite", lambda a: True)
        low, high = vector(self.action_low, 6), vector(self.action_high, 6)
        if low is not None and high is not None and not np.all(high > low):
            yield "action_high", self.action_high, "must exceed action_low in every entry"
        for name in ("error_limits", "obs_scale_e", "obs_scale_e_dot"):
            yield from check_list(name, getattr(self, name), 6, "entries must be > 0", lambda a: a > 0)


MAX_LAYER_WIDTH = 4096  # a 4096 x 4096 layer is 64 MB of float32 weights, with Adam's state 256 MB


@dataclass
class TrainerConfig:
    """The agent and its training (Table 1 for DDPG; TD3 adds twin critics, delay, smoothing)."""

    name: str = "ddpg"
    actor_hidden: list[int] = MISSING
    critic_hidden: list[int] = MISSING
    lr_actor: float = MISSING
    lr_critic: float = MISSING
    gamma: float = MISSING
    tau: float = MISSING
    batch_size: int = MISSING
    buffer_size: int = MISSING
    twin_critics: bool = False
    policy_delay: int = 1
    target_noise: float = 0.0
    target_noise_clip: float = 0.5
    episodes: int = MISSING
    warmup_steps: int = MISSING  # env steps (experiment=paper_training: 1000)
    noise_start: float = MISSING
    noise_end: float = MISSING
    updates_per_step: int = 1
    threads: int = 1
    checkpoint_every: int = 10  # episodes
    eval_every: int = 10  # episodes: the current actor as DIISMC on the evaluation scenario
    eval_seeds: int = 10  # noise seeds of that evaluation (those of auvctl eval)
    eval_experiment: str = "paper_table4"  # the experiment preset that defines it

    def check(self) -> Iterator[Violation]:
        yield from check_positive(self, "lr_actor", "lr_critic", "tau", "batch_size", "buffer_size", "episodes",
                                   "policy_delay", "threads", "checkpoint_every", "eval_every", "eval_seeds")
        if self.buffer_size > 0 and (rule := too_big(self.buffer_size * TRANSITION_BYTES)) is not None:
            yield "buffer_size", self.buffer_size, f"the replay buffer {rule}"
        if not 0.0 <= self.gamma < 1.0:
            yield "gamma", self.gamma, "must be in [0, 1)"
        if self.tau > 1.0:
            yield "tau", self.tau, "must be in (0, 1]"
        for name in ("warmup_steps", "noise_start", "noise_end", "target_noise", "target_noise_clip"):
            if not getattr(self, name) >= 0:
                yield name, getattr(self, name), "must be >= 0"
        for name in ("actor_hidden", "critic_hidden"):
            sizes = getattr(self, name)
            if len(sizes) != 2 or not all(isinstance(n, int) and n > 0 for n in sizes):
                yield name, sizes, "must be two positive layer sizes"
            elif max(sizes) > MAX_LAYER_WIDTH:  # (100000 x 100000 was a 40 GB allocation, found after the run began)
                yield name, list(sizes), f"must be layer sizes of at most {MAX_LAYER_WIDTH:,}"
        if isinstance(self.updates_per_step, bool) or not (isinstance(self.updates_per_step, int)
                                                           and 1 <= self.updates_per_step <= 1000):
            yield "updates_per_step", self.updates_per_step, "must be a count of gradient steps in [1, 1000]"


CONTROLLER_SCHEMAS: dict[str, type] = {"smc": SMCConfig, "iismc": IISMCConfig, "diismc": DIISMCConfig}


def build_vehicle(config: Any, checked: bool = True, key: str = "vehicle") -> AUV:
    """The :class:`~auvctl.vehicle.AUV` of a VehicleConfig, or of a DictConfig/dict of one (Table 2's:
    :func:`auvctl.compose.paper_vehicle`); invalid values raise ConfigError naming ``key.<field>``
    (``checked=False``: the caller has checked them)."""
    from omegaconf import OmegaConf

    from auvctl.vehicle import AUV

    if not isinstance(config, VehicleConfig):
        from omegaconf.errors import MissingMandatoryValue

        try:
            config = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(VehicleConfig), config))
        except MissingMandatoryValue as exc:  # a partial vehicle: the schema fills in no numbers
            raise ConfigError(f"{key}.{exc.full_key}", MISSING, MISSING_RULE) from None
    if checked:
        validate(config, f"{key}.")
    return AUV(config)
