"""controllers: one interface, the paper's six controllers (see :mod:`controllers.base`).

Build one by name with :func:`make`::

    >>> import controllers
    >>> c = controllers.make("pid", kp_z=8.0)
    >>> c.name, c.label, c.gains.kp_z
    ('pid', 'PID', 8.0)
    >>> controllers.NAMES
    ('pid', 'lqr', 'fbl_pp', 'fbl_lqr', 'smc', 'msmc')

========  =========  ======================================  =====================
name      label      class                                   gains
========  =========  ======================================  =====================
pid       PID        :class:`controllers.pid.PIDController`    :class:`PIDGains`
lqr       LQR        :class:`controllers.lqr.LQRController`    :class:`LQRGains`
fbl_pp    FBL+PP     :class:`controllers.fbl.FBLPPController`  :class:`FBLPPGains`
fbl_lqr   FBL+LQR    :class:`controllers.fbl.FBLLQRController` :class:`FBLLQRGains`
smc       SMC        :class:`controllers.smc.SMCController`    :class:`SMCGains`
msmc      MSMC       :class:`controllers.smc.MSMCController`   :class:`MSMCGains`
========  =========  ======================================  =====================
"""
from __future__ import annotations

from collections.abc import Mapping

from .base import Controller, ControllerError, STATE_NAMES
from .params import QuadrotorParams
from .pid import PIDController, PIDGains
from .lqr import LQRController, LQRGains
from .fbl import FBLPPController, FBLPPGains, FBLLQRController, FBLLQRGains
from .smc import SMCController, SMCGains, MSMCController, MSMCGains
from .linear_model import hover_linearization
from ._common import with_overrides

CONTROLLERS = {
    "pid": PIDController,
    "lqr": LQRController,
    "fbl_pp": FBLPPController,
    "fbl_lqr": FBLLQRController,
    "smc": SMCController,
    "msmc": MSMCController,
}
"""Controller class by name."""

NAMES = tuple(CONTROLLERS)
"""The six controller names, in the paper's order."""

LABELS = {name: cls.label for name, cls in CONTROLLERS.items()}
"""Display label by name: PID, LQR, FBL+PP, FBL+LQR, SMC, MSMC."""

GAINS = {name: cls.gains_class for name, cls in CONTROLLERS.items()}
"""Gains dataclass by controller name."""


def default_gains(name: str):
    """The default gains dataclass instance of controller ``name``."""
    return GAINS[_check_name(name)]()


def _check_name(name: str) -> str:
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; allowed: {list(NAMES)}")
    return name


def make(name: str, params: QuadrotorParams | Mapping | None = None, *, gains=None, **overrides) -> Controller:
    """Build a controller by name.

    Parameters
    ----------
    name : str
        One of :data:`NAMES`: ``pid``, ``lqr``, ``fbl_pp``, ``fbl_lqr``, ``smc``, ``msmc``.
    params : QuadrotorParams or mapping, optional
        Plant parameters the controller is designed for (a mapping holds
        QuadrotorParams field names, e.g. ``{"m": 0.7}``); default OS4.
    gains : gains dataclass, optional
        A complete gains object of the controller's class (default: its defaults).
    **overrides
        Gain fields to replace, e.g. ``kp_z=8.0``. For ``lqr`` only, ``A`` and ``B``
        (12x12, 12x4) replace the analytic hover linearisation.

    Returns
    -------
    Controller
        Already reset (dt = 1 ms); the engine calls ``reset(dt=...)`` again.

    Raises
    ------
    ValueError
        Unknown controller (lists the six), unknown gain (names it, lists the allowed
        ones), or an invalid gain value.

    Examples
    --------
    >>> make("smc").label
    'SMC'
    >>> make("pid", kq=1.0)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: unknown gain(s) ['kq'] for PIDGains; allowed: [...]
    """
    cls = CONTROLLERS[_check_name(name)]
    if isinstance(params, Mapping):
        params = QuadrotorParams().with_values(**params)
    elif params is not None and not isinstance(params, QuadrotorParams):
        raise TypeError(f"params = {params!r}: expected QuadrotorParams, a mapping of its fields, or None")
    extra = {}
    if name == "lqr":
        for key in ("A", "B"):
            if key in overrides:
                extra[key] = overrides.pop(key)
    base = gains if gains is not None else cls.gains_class()
    if not isinstance(base, cls.gains_class):
        raise TypeError(f"gains for {name!r} must be {cls.gains_class.__name__}, not {type(base).__name__}")
    if overrides:
        base = with_overrides(base, **overrides)
    return cls(params=params, gains=base, **extra)


__all__ = ["Controller", "ControllerError", "STATE_NAMES", "QuadrotorParams", "make", "NAMES", "LABELS",
           "CONTROLLERS", "GAINS", "default_gains", "hover_linearization",
           "PIDController", "PIDGains", "LQRController", "LQRGains", "FBLPPController", "FBLPPGains",
           "FBLLQRController", "FBLLQRGains", "SMCController", "SMCGains", "MSMCController", "MSMCGains"]
