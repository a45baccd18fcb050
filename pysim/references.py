"""Reference trajectories with analytic derivatives up to the 4th (snap).

Every reference maps time to an array of shape (4, 5): rows ``x, y, z, psi``
(m, m, m, rad), column k the k-th time derivative (k = 0..4). The engine samples
a reference once for the whole time grid (:meth:`Reference.sample`), outside the
per-step loop.

Examples
--------
>>> import numpy as np
>>> ref = Helix(radius=1.0, omega=0.5)
>>> ref.sample(np.array([0.0]))[0, 1, :2]      # y and y_dot at t = 0 [m, m/s]
array([0. , 0.5])
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, is_dataclass

import numpy as np

ROWS = ("x", "y", "z", "psi")
"""The outputs a reference gives, in the order of its rows."""
ORDERS = 5
"""Derivative orders carried: 0 (value) to 4 (snap)."""


def _check_finite(owner: str, **values: float) -> None:
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{owner}.{name} = {value!r}: must be a finite number")


def _harmonic(amplitude: float, omega: float, phase: float, times: np.ndarray, kind: str) -> np.ndarray:
    """amplitude * sin(omega t + phase) (or cos) and its 4 derivatives, shape (N, 5)."""
    arg = omega * times + phase
    s, c = np.sin(arg), np.cos(arg)
    if kind == "sin":
        series = (s, c, -s, -c, s)
    else:
        series = (c, -s, -c, s, c)
    return np.stack([amplitude * omega**k * series[k] for k in range(ORDERS)], axis=-1)


def _polynomial(c0: float, c1: float, times: np.ndarray) -> np.ndarray:
    """c0 + c1 t and its derivatives, shape (N, 5)."""
    out = np.zeros((times.size, ORDERS))
    out[:, 0] = c0 + c1 * times
    out[:, 1] = c1
    return out


class Reference:
    """Base class of references. Subclasses implement :meth:`sample`."""

    kind = "reference"

    def sample(self, times: np.ndarray) -> np.ndarray:
        """Reference and derivatives on a time grid: shape (N, 4, 5) for N times [s]."""
        raise NotImplementedError

    def __call__(self, t: float) -> np.ndarray:
        """Reference at one time ``t`` [s]: shape (4, 5)."""
        return self.sample(np.array([float(t)]))[0]

    def describe(self) -> dict:
        """The reference's kind and settings (its dataclass fields, if it is one), for reports."""
        return {"kind": self.kind, **(asdict(self) if is_dataclass(self) else {})}


@dataclass(frozen=True)
class Step(Reference):
    """Simultaneous steps in x, y, z [m] and psi [rad] at time ``t_step`` [s].

    Before ``t_step`` the reference is ``initial`` (x, y, z, psi); from then on
    ``initial + (x, y, z, psi)``. All derivatives are zero (a true step).

    The defaults are the paper's step test, all four outputs at once (1 m, 1 m,
    1 m, 0.5 rad): ``Step(x=1.0)`` still steps y, z and psi; give 0 for the
    outputs that should stay, e.g. ``Step(x=1.0, y=0, z=0, psi=0)``.

    Examples
    --------
    >>> Step(x=1.0, y=0.0, z=0.0, psi=0.0)(0.5)[:, 0]
    array([1., 0., 0., 0.])
    """

    x: float = 1.0
    y: float = 1.0
    z: float = 1.0
    psi: float = 0.5
    t_step: float = 0.0
    initial: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    kind = "step"

    def __post_init__(self) -> None:
        _check_finite("Step", x=self.x, y=self.y, z=self.z, psi=self.psi, t_step=self.t_step)
        if len(self.initial) != 4:
            raise ValueError(f"Step.initial = {self.initial!r}: must hold 4 values (x, y, z, psi)")
        _check_finite("Step", **{f"initial[{i}]": v for i, v in enumerate(self.initial)})

    @property
    def amplitudes(self) -> tuple[float, float, float, float]:
        """Step sizes of x, y, z [m] and psi [rad]."""
        return (self.x, self.y, self.z, self.psi)

    def sample(self, times: np.ndarray) -> np.ndarray:
        times = np.asarray(times, dtype=float)
        out = np.zeros((times.size, 4, ORDERS))
        after = times >= self.t_step
        for row, (start, size) in enumerate(zip(self.initial, self.amplitudes)):
            out[:, row, 0] = np.where(after, start + size, start)
        return out


@dataclass(frozen=True)
class Helix(Reference):
    """Helix: x = xc + R cos(w t), y = yc + R sin(w t), z = z0 + vz t, psi constant.

    Horizontal speed R w [m/s]; defaults give 0.5 m/s horizontally and 0.1 m/s up.

    Parameters
    ----------
    radius : float
        R [m].
    omega : float
        w [rad/s].
    climb_rate : float
        vz [m/s].
    center : tuple
        (xc, yc) [m].
    z0 : float
        Height at t = 0 [m].
    psi : float
        Heading [rad].
    """

    radius: float = 1.0
    omega: float = 0.5
    climb_rate: float = 0.1
    center: tuple[float, float] = (0.0, 0.0)
    z0: float = 0.0
    psi: float = 0.0
    kind = "helix"

    def __post_init__(self) -> None:
        _check_finite("Helix", radius=self.radius, omega=self.omega, climb_rate=self.climb_rate,
                      z0=self.z0, psi=self.psi, xc=self.center[0], yc=self.center[1])
        if self.radius <= 0:
            raise ValueError(f"Helix.radius = {self.radius!r} m: must be > 0")

    def sample(self, times: np.ndarray) -> np.ndarray:
        times = np.asarray(times, dtype=float)
        out = np.empty((times.size, 4, ORDERS))
        out[:, 0] = _harmonic(self.radius, self.omega, 0.0, times, "cos")
        out[:, 0, 0] += self.center[0]
        out[:, 1] = _harmonic(self.radius, self.omega, 0.0, times, "sin")
        out[:, 1, 0] += self.center[1]
        out[:, 2] = _polynomial(self.z0, self.climb_rate, times)
        out[:, 3] = _polynomial(self.psi, 0.0, times)
        return out


@dataclass(frozen=True)
class FigureEight(Reference):
    """Lissajous figure-eight: x = A sin(w t), y = (A/2) sin(2 w t), z = z0, psi constant.

    Starts at the origin; its RMS speed is A w [m/s] (0.5 m/s with the defaults).
    """

    amplitude: float = 1.0
    omega: float = 0.5
    z0: float = 0.0
    psi: float = 0.0
    kind = "figure_eight"

    def __post_init__(self) -> None:
        _check_finite("FigureEight", amplitude=self.amplitude, omega=self.omega, z0=self.z0, psi=self.psi)
        if self.amplitude <= 0:
            raise ValueError(f"FigureEight.amplitude = {self.amplitude!r} m: must be > 0")

    def sample(self, times: np.ndarray) -> np.ndarray:
        times = np.asarray(times, dtype=float)
        out = np.empty((times.size, 4, ORDERS))
        out[:, 0] = _harmonic(self.amplitude, self.omega, 0.0, times, "sin")
        out[:, 1] = _harmonic(self.amplitude / 2.0, 2.0 * self.omega, 0.0, times, "sin")
        out[:, 2] = _polynomial(self.z0, 0.0, times)
        out[:, 3] = _polynomial(self.psi, 0.0, times)
        return out


@dataclass(frozen=True)
class LeeBenchmark(Reference):
    """Lee, Leok & McClamroch (2010) benchmark: [0.4 t, 0.4 sin(pi t), 0.6 cos(pi t)] m, psi constant.

    ``speed``, ``amplitude_y``, ``amplitude_z`` and ``omega`` default to the paper's
    0.4 m/s, 0.4 m, 0.6 m and pi rad/s.
    """

    speed: float = 0.4
    amplitude_y: float = 0.4
    amplitude_z: float = 0.6
    omega: float = math.pi
    psi: float = 0.0
    kind = "lee"

    def __post_init__(self) -> None:
        _check_finite("LeeBenchmark", speed=self.speed, amplitude_y=self.amplitude_y,
                      amplitude_z=self.amplitude_z, omega=self.omega, psi=self.psi)

    def sample(self, times: np.ndarray) -> np.ndarray:
        times = np.asarray(times, dtype=float)
        out = np.empty((times.size, 4, ORDERS))
        out[:, 0] = _polynomial(0.0, self.speed, times)
        out[:, 1] = _harmonic(self.amplitude_y, self.omega, 0.0, times, "sin")
        out[:, 2] = _harmonic(self.amplitude_z, self.omega, 0.0, times, "cos")
        out[:, 3] = _polynomial(self.psi, 0.0, times)
        return out


REFERENCES = {cls.kind: cls for cls in (Step, Helix, FigureEight, LeeBenchmark)}
"""Reference classes by kind name, for scenario files."""


def make_reference(kind: str, **settings) -> Reference:
    """Build a reference by kind (``step``, ``helix``, ``figure_eight``, ``lee``).

    Raises ValueError naming an unknown kind or setting and what is allowed.
    """
    try:
        cls = REFERENCES[kind]
    except KeyError:
        raise ValueError(f"unknown reference kind {kind!r}; allowed: {sorted(REFERENCES)}") from None
    allowed = set(cls.__dataclass_fields__)
    unknown = sorted(set(settings) - allowed)
    if unknown:
        raise ValueError(f"reference {kind!r}: unknown setting(s) {unknown}; allowed: {sorted(allowed)}")
    for key in ("initial", "center"):
        if key in settings and isinstance(settings[key], list):
            settings[key] = tuple(settings[key])
    return cls(**settings)
