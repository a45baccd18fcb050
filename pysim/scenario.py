"""A scenario: what one closed-loop run does, as data.

A scenario names the reference, the duration, the control (communication) step,
the plant parameters, the initial state and the disturbance inputs as functions
of time. It knows nothing of controllers.

Examples
--------
>>> from pysim.references import Step
>>> s = Scenario("step", Step(), duration=10.0)
>>> s.steps
10000
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .references import Reference
from .result import STATE_NAMES, DISTURBANCE_NAMES


@dataclass(frozen=True)
class DivergenceBounds:
    """Limits past which a run counts as diverged.

    Attributes
    ----------
    max_tilt : float
        Largest |phi| or |theta| [rad] (default 90 deg: past it the Euler model is meaningless).
    max_position_error : float
        Largest distance [m] between position and reference position.
    """

    max_tilt: float = math.pi / 2
    max_position_error: float = 50.0


DisturbanceFunction = Callable[[np.ndarray], np.ndarray]
"""Maps times, shape (N,), to disturbance inputs, shape (N, 6): Fd_x, Fd_y, Fd_z [N], Md_x, Md_y, Md_z [N m]."""


@dataclass(frozen=True)
class Scenario:
    """One closed-loop experiment.

    Parameters
    ----------
    name : str
        Name used in results and reports.
    reference : Reference
        Desired x, y, z, psi with derivatives.
    duration : float
        Length of the run [s], > 0.
    control_step : float
        Communication step [s], > 0, dividing ``duration`` (default 1 ms).
    parameters : dict
        FMU parameters by their FMU name (``m``, ``saturate``, ``eta1`` ...).
    initial_state : dict
        Initial values by state name (``x``, ``psi_dot`` ...); others start at 0.
    disturbance : callable, optional
        Times (N,) -> inputs (N, 6) in :data:`pysim.result.DISTURBANCE_NAMES` order.
    bounds : DivergenceBounds
        When to stop a run as diverged.
    """

    name: str
    reference: Reference
    duration: float
    control_step: float = 1e-3
    parameters: dict = field(default_factory=dict)
    initial_state: dict = field(default_factory=dict)
    disturbance: DisturbanceFunction | None = None
    bounds: DivergenceBounds = field(default_factory=DivergenceBounds)

    def __post_init__(self) -> None:
        if not isinstance(self.reference, Reference):
            raise TypeError(f"scenario {self.name!r}: reference = {self.reference!r} is not a pysim Reference")
        for key in ("duration", "control_step"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"scenario {self.name!r}: {key} = {value!r} s: must be a finite number > 0")
        ratio = self.duration / self.control_step
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio):
            raise ValueError(f"scenario {self.name!r}: control_step = {self.control_step!r} s does not divide "
                             f"duration = {self.duration!r} s into whole steps")
        unknown = sorted(set(self.initial_state) - set(STATE_NAMES))
        if unknown:
            raise ValueError(f"scenario {self.name!r}: unknown initial state name(s) {unknown}; "
                             f"allowed: {list(STATE_NAMES)}")
        for name, value in self.initial_state.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"scenario {self.name!r}: initial_state {name} = {value!r}: must be a finite number")

    @property
    def steps(self) -> int:
        """Number of communication steps."""
        return int(round(self.duration / self.control_step))

    def times(self) -> np.ndarray:
        """Sample times [s], shape (steps + 1,), from 0 to ``duration``."""
        return np.arange(self.steps + 1) * self.control_step

    def initial_state_vector(self) -> np.ndarray:
        """Initial state, shape (12,)."""
        return np.array([float(self.initial_state.get(n, 0.0)) for n in STATE_NAMES])

    def disturbance_samples(self, times: np.ndarray) -> np.ndarray:
        """Disturbance inputs on the time grid, shape (N, 6); zeros without a disturbance."""
        if self.disturbance is None:
            return np.zeros((times.size, len(DISTURBANCE_NAMES)))
        values = np.asarray(self.disturbance(times), dtype=float)
        if values.shape != (times.size, len(DISTURBANCE_NAMES)):
            raise ValueError(f"scenario {self.name!r}: disturbance returned shape {values.shape}, "
                             f"expected {(times.size, len(DISTURBANCE_NAMES))} ({', '.join(DISTURBANCE_NAMES)})")
        if not np.all(np.isfinite(values)):
            raise ValueError(f"scenario {self.name!r}: disturbance returned non-finite values")
        return values
