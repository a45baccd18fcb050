"""Helpers shared by the controllers: gain validation, angle wrapping, the exact
inversion of desired accelerations into thrust and attitude, sign and saturation.

Everything here works on plain floats (``math``), because ``control()`` runs once
per 1 ms step in Python.
"""
from __future__ import annotations

import math
from dataclasses import fields, replace

TWO_PI = 2.0 * math.pi


def check_gains(obj, positive=(), nonnegative=(), vectors=()) -> None:
    """Validate a gains dataclass: named fields finite and > 0 / >= 0.

    ``vectors`` maps a field name to (length, rule) for tuple fields, rule
    ``"positive"``, ``"nonnegative"`` or ``"negative"`` (for poles).
    """
    owner = type(obj).__name__
    for name in positive:
        v = getattr(obj, name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise ValueError(f"{owner}.{name} = {v!r}: must be a finite number > 0")
    for name in nonnegative:
        v = getattr(obj, name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ValueError(f"{owner}.{name} = {v!r}: must be a finite number >= 0")
    for name, (length, rule) in dict(vectors).items():
        v = getattr(obj, name)
        try:
            values = tuple(float(x) for x in v)
        except (TypeError, ValueError):
            raise ValueError(f"{owner}.{name} = {v!r}: must be a sequence of {length} numbers") from None
        if len(values) != length:
            raise ValueError(f"{owner}.{name} = {v!r}: must hold {length} numbers, not {len(values)}")
        ok = {"positive": lambda x: x > 0, "nonnegative": lambda x: x >= 0,
              "negative": lambda x: x < 0}[rule]
        if not all(math.isfinite(x) and ok(x) for x in values):
            raise ValueError(f"{owner}.{name} = {v!r}: every entry must be a finite number "
                             f"{ {'positive': '> 0', 'nonnegative': '>= 0', 'negative': '< 0'}[rule] }")
        object.__setattr__(obj, name, values)


def with_overrides(gains, **overrides):
    """Copy of a gains dataclass with some fields replaced; unknown names raise ValueError."""
    allowed = [f.name for f in fields(gains)]
    unknown = sorted(set(overrides) - set(allowed))
    if unknown:
        raise ValueError(f"unknown gain(s) {unknown} for {type(gains).__name__}; allowed: {allowed}")
    return replace(gains, **overrides)


def wrap_angle(a: float) -> float:
    """Angle wrapped to [-pi, pi) [rad]."""
    return (a + math.pi) % TWO_PI - math.pi


def sign(s: float) -> float:
    """sgn(s): -1, 0 or +1."""
    return 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)


def sat(s: float) -> float:
    """Unit saturation, eq. (36): s for |s| <= 1, sgn(s) otherwise."""
    return 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)


def invert_acceleration(ax: float, ay: float, az: float, psi: float, m: float, g: float,
                        max_tilt: float) -> tuple[float, float, float]:
    """Thrust and attitude that give the world-frame acceleration (ax, ay, az) at yaw psi.

    Exact inversion of the translational equations (notes section 4)::

        U1      = m sqrt(ax^2 + ay^2 + (az + g)^2)
        theta_d = atan2(ax cos psi + ay sin psi, az + g)
        phi_d   = asin(m (ax sin psi - ay cos psi) / U1)

    ``az + g`` is floored at 0.1 g (the quadrotor cannot pull down) and both
    angles are clamped to +-``max_tilt`` [rad]. Returns (U1 [N], phi_d, theta_d [rad]).
    """
    azg = az + g
    floor = 0.1 * g
    if azg < floor:
        azg = floor
    c, s = math.cos(psi), math.sin(psi)
    a_norm = math.sqrt(ax * ax + ay * ay + azg * azg)
    theta_d = math.atan2(ax * c + ay * s, azg)
    arg = (ax * s - ay * c) / a_norm
    phi_d = math.asin(1.0 if arg > 1.0 else (-1.0 if arg < -1.0 else arg))
    if theta_d > max_tilt:
        theta_d = max_tilt
    elif theta_d < -max_tilt:
        theta_d = -max_tilt
    if phi_d > max_tilt:
        phi_d = max_tilt
    elif phi_d < -max_tilt:
        phi_d = -max_tilt
    return m * a_norm, phi_d, theta_d
