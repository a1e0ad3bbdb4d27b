"""The controller interface every controller implements, built-in or a user's own."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from auvctl.scenario.trajectory import Reference


class Controller(ABC):
    """Maps the measured state, the reference and the time to a generalized force command.

    The simulator calls ``reset()`` once before an episode, then ``command()`` once per
    control step with the *measured* (noisy) state; the command is held over the step, and
    ``applied()`` tells the controller what the thrusters made of it.
    """

    compiled_law = False
    """Whether the simulator may run this law compiled instead of calling :meth:`command` step by
    step (the sliding-mode kernel of ``sim/kernel.py``, driven through ``gain_schedule``); a
    user's own controller runs in the Python loop."""

    def reset(self) -> None:  # noqa: B027  (optional hook: a stateless controller needs none)
        """Clear internal state (integrators, filters) before an episode."""

    @abstractmethod
    def command(self, t: float, eta: np.ndarray, nu: np.ndarray, ref: Reference) -> np.ndarray:
        """tau_cmd (6,), body frame [N, N m], for measured eta, nu at time t."""

    def applied(self, tau_p: np.ndarray) -> None:  # noqa: B027  (optional hook)
        """The generalized force the thrusters actually produced for the last command (after
        allocation and saturation); the simulator calls it after each command. A controller
        that observes the plant (a disturbance observer) needs it."""
