"""controllers: one interface, the paper's six controllers (see :mod:`controllers.base`)."""
from .base import Controller, ControllerError, STATE_NAMES
from .params import QuadrotorParams

__all__ = ["Controller", "ControllerError", "STATE_NAMES", "QuadrotorParams"]
