"""The plant: one loaded instance of the quadrotor FMU, driven through fmpy.

:class:`Plant` loads the FMU once (extract, read the modelDescription, load the
binary, instantiate) and is then reused across runs with ``fmi2Reset``. The names
of its variables are looked up once, at load time; the per-step calls
(:meth:`Plant.step`) go straight to the FMI functions through preallocated ctypes
buffers, without allocation or name lookup.

:func:`default_fmu` gives the FMU built from this repository, building it first
when it is missing or older than its sources; :func:`plant` keeps one
:class:`Plant` per process and FMU file.
"""
from __future__ import annotations

import ctypes
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import (FMU2Model, FMU2Slave, calloc, free, fmi2CallbackAllocateMemoryTYPE,
                       fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                       fmi2OK, fmi2Warning, fmi2True)

from .result import STATE_NAMES, INPUT_NAMES, DISTURBANCE_NAMES, ROTOR_NAMES

OUTPUT_NAMES = STATE_NAMES + ROTOR_NAMES + tuple(f"{n}_applied" for n in INPUT_NAMES)
"""Outputs read after every step, in this order: 12 states, 4 rotor speeds, 4 applied inputs."""
INPUT_VARIABLES = INPUT_NAMES + DISTURBANCE_NAMES
"""Inputs written before every step, in this order: U1..U4, then the 6 disturbances."""

FMU_ENV = "QUADROTOR_FMU"
"""Environment variable naming an FMU file to use instead of the one built from the repo."""

STATUS_NAMES = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal", 5: "fmi2Pending"}


class PlantError(RuntimeError):
    """An FMI call failed outside a run's steps (load, parameters, initialisation)."""


def default_fmu() -> Path:
    """Path of the FMU to use: ``$QUADROTOR_FMU`` if set, else ``build/Quadrotor.fmu``
    of this repository (``~/.cache/quadrotor-fmu/`` for an installed package),
    (re)built when missing or older than any of its sources."""
    override = os.environ.get(FMU_ENV)
    if override:
        path = Path(override)
        if not path.is_file():
            raise FileNotFoundError(f"{FMU_ENV}={override!r}: no such FMU file")
        return path
    from fmu import builder

    checkout = Path(builder.__file__).resolve().parent.parent
    if (checkout / "pyproject.toml").is_file():   # a source checkout: build/ beside the sources
        out_dir = checkout / "build"
    else:                                          # an installed package: the user's cache
        out_dir = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "quadrotor-fmu"
    path = out_dir / "Quadrotor.fmu"
    if not path.is_file() or path.stat().st_mtime < max(p.stat().st_mtime for p in builder.source_files()):
        path = builder.build_fmu(out_dir)
    return path


class _LogCapture:
    """Keeps the FMU's log messages of the current run (the FMI logger callback)."""

    def __init__(self) -> None:
        self.messages: list[str] = []

    def __call__(self, env, instance_name, status, category, message) -> None:
        text = message.decode("utf-8", "replace").replace("%%", "%") if message else ""
        self.messages.append(f"[{STATUS_NAMES.get(status, status)}] {text}")
        del self.messages[:-20]

    def last(self) -> str:
        return self.messages[-1] if self.messages else "(the FMU logged no message)"


def _callbacks(capture: _LogCapture) -> fmi2CallbackFunctions:
    """FMI callbacks whose logger feeds ``capture``.

    fmpy's ``addLoggerProxy`` is not used: it keeps one logger for the whole
    process, so a second instance would take over the first one's messages (and
    leave it calling a freed callback). The quadrotor FMU formats its messages
    itself and passes no variadic arguments; a literal percent sign reaches the
    logger as "%%" and is unescaped in :class:`_LogCapture`.
    """
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(capture)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return callbacks


class _FmuFile:
    """An extracted FMU: its modelDescription and the value references by name."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.description = read_model_description(str(self.path))
        self.unzip_dir = extract(str(self.path), unzipdir=tempfile.mkdtemp(prefix="quadrotor-fmu-"))
        self.variables = {v.name: v for v in self.description.modelVariables}

    def variable(self, name: str):
        try:
            return self.variables[name]
        except KeyError:
            raise KeyError(f"the FMU {self.path.name} has no variable {name!r}") from None

    def vr_array(self, names) -> ctypes.Array:
        return (ctypes.c_uint * len(names))(*(self.variable(n).valueReference for n in names))

    def parameter_names(self) -> list[str]:
        return [v.name for v in self.description.modelVariables if v.causality == "parameter"]

    def check_parameters(self, parameters: dict) -> None:
        """Raise ValueError naming an unknown parameter or a value of the wrong type."""
        allowed = self.parameter_names()
        for name, value in parameters.items():
            if name not in allowed:
                raise ValueError(f"unknown FMU parameter {name!r}; allowed: {allowed}")
            kind = self.variables[name].type
            if kind == "Boolean" and not isinstance(value, bool):
                raise ValueError(f"FMU parameter {name} = {value!r}: must be true or false")
            if kind == "Real" and (isinstance(value, bool) or not isinstance(value, (int, float))):
                raise ValueError(f"FMU parameter {name} = {value!r}: must be a number")

    def cleanup(self) -> None:
        shutil.rmtree(self.unzip_dir, ignore_errors=True)


class Plant:
    """One Co-Simulation instance of the quadrotor FMU, reusable across runs.

    Parameters
    ----------
    fmu_path : str or Path, optional
        FMU file (default: :func:`default_fmu`).

    Examples
    --------
    >>> p = Plant()
    >>> p.start({"saturate": True}, np.zeros(12))
    >>> p.inputs[:4] = [0.65 * 9.81, 0.0, 0.0, 0.0]   # hover: U1 = m g
    >>> p.step(0.0, 1e-3), float(p.outputs[6])       # status fmi2OK, z [m]
    (0, 0.0)
    >>> p.close()
    """

    def __init__(self, fmu_path: str | Path | None = None) -> None:
        self.file = _FmuFile(fmu_path if fmu_path is not None else default_fmu())
        md = self.file.description
        self.log = _LogCapture()
        self._callbacks = _callbacks(self.log)
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.file.unzip_dir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName="quadrotor")
        self.fmu.instantiate(callbacks=self._callbacks)
        # Preallocated buffers and raw FMI functions for the per-step calls.
        self.inputs = np.zeros(len(INPUT_VARIABLES))
        self.outputs = np.zeros(len(OUTPUT_NAMES))
        self._inputs_ptr = self.inputs.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._outputs_ptr = self.outputs.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._input_vrs = self.file.vr_array(INPUT_VARIABLES)
        self._output_vrs = self.file.vr_array(OUTPUT_NAMES)
        self._n_inputs = len(INPUT_VARIABLES)
        self._n_outputs = len(OUTPUT_NAMES)
        # fmpy's raw ctypes functions: they return the status instead of raising.
        self._fmi = self.fmu._functions
        self._do_step = self._fmi["fmi2DoStep"]
        self._set_real = self._fmi["fmi2SetReal"]
        self._get_real = self._fmi["fmi2GetReal"]
        self._component = self.fmu.component
        self._initial_vrs = self.file.vr_array([f"{n}_0" for n in STATE_NAMES])
        self.start_inputs = np.array([float(self.file.variable(n).start or 0.0) for n in INPUT_NAMES])
        """U1..U4 as the FMU starts them (its start values): what it applies before any command."""

    def _check(self, status: int, what: str) -> None:
        if status > fmi2Warning:
            raise PlantError(f"{what} failed with {STATUS_NAMES.get(status, status)}: {self.log.last()}")

    def start(self, parameters: dict, initial_state: np.ndarray, start_time: float = 0.0,
              disturbances: bool = True) -> None:
        """Reset the instance, set parameters and initial state, and initialise it.

        Parameters
        ----------
        parameters : dict
            FMU parameter values by name (others keep their defaults).
        initial_state : ndarray, shape (12,)
            Initial state in :data:`pysim.result.STATE_NAMES` order.
        disturbances : bool
            Whether :meth:`step` writes the 6 disturbance inputs too (else only
            U1..U4; the disturbances then stay at their start value 0).
        """
        self._n_inputs = len(INPUT_VARIABLES) if disturbances else len(INPUT_NAMES)
        self.file.check_parameters(parameters)
        fmi, c = self._fmi, self._component
        # fmi2Reset is allowed in every mode, the Error mode of a failed step included.
        self._check(fmi["fmi2Reset"](c), "fmi2Reset")
        self.log.messages.clear()
        for name, value in parameters.items():
            vr = (ctypes.c_uint * 1)(self.file.variables[name].valueReference)
            if isinstance(value, bool):
                self._check(fmi["fmi2SetBoolean"](c, vr, 1, (ctypes.c_int * 1)(int(value))), f"setting {name} = {value}")
            else:
                self._check(fmi["fmi2SetReal"](c, vr, 1, (ctypes.c_double * 1)(float(value))), f"setting {name} = {value}")
        x0 = np.ascontiguousarray(initial_state, dtype=float)
        self._check(fmi["fmi2SetReal"](c, self._initial_vrs, 12, x0.ctypes.data_as(ctypes.POINTER(ctypes.c_double))),
                    "setting the initial state")
        self._check(fmi["fmi2SetupExperiment"](c, 0, 0.0, start_time, 0, 0.0), "fmi2SetupExperiment")
        self._check(fmi["fmi2EnterInitializationMode"](c), "fmi2EnterInitializationMode")
        self._check(fmi["fmi2ExitInitializationMode"](c), "fmi2ExitInitializationMode")
        self._check(self.read(), "reading the initial outputs")

    def read(self) -> int:
        """Read the outputs into :attr:`outputs`; returns the FMI status."""
        return self._get_real(self._component, self._output_vrs, self._n_outputs, self._outputs_ptr)

    def step(self, t: float, h: float) -> int:
        """Write :attr:`inputs`, step from ``t`` by ``h`` [s], read :attr:`outputs`.

        Returns the worst FMI status of the three calls (0 = fmi2OK); the FMU's
        message is in ``self.log.last()``.
        """
        c = self._component
        status = self._set_real(c, self._input_vrs, self._n_inputs, self._inputs_ptr)
        if status > fmi2Warning:
            return status
        status = self._do_step(c, t, h, fmi2True)
        if status > fmi2Warning:
            return status
        return self._get_real(c, self._output_vrs, self._n_outputs, self._outputs_ptr)

    def close(self) -> None:
        """Terminate and free the instance and remove the extracted files."""
        self._fmi["fmi2Terminate"](self._component)  # refused (harmlessly) in the Error mode
        self.fmu.freeInstance()
        self.file.cleanup()


_PLANTS: dict[Path, Plant] = {}


def plant(fmu_path: str | Path | None = None) -> Plant:
    """The process's :class:`Plant` for an FMU file, loaded on first use and then reused."""
    path = Path(fmu_path if fmu_path is not None else default_fmu()).resolve()
    if path not in _PLANTS:
        _PLANTS[path] = Plant(path)
    return _PLANTS[path]


def _check_vector(name: str, value: np.ndarray, size: int) -> None:
    if value.shape != (size,) or not np.all(np.isfinite(value)):
        raise ValueError(f"linearize: {name} must be {size} finite numbers, got shape {value.shape}: {value!r}")


def linearize(parameters: dict | None = None, fmu_path: str | Path | None = None,
              state: np.ndarray | None = None, inputs: np.ndarray | None = None,
              delta: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Linearise the FMU at an operating point by central differences of its derivatives.

    Uses the FMU's Model Exchange interface: dx/dt = f(x, U) is evaluated at
    ``x +- delta e_i`` and ``U +- delta e_j``.

    Parameters
    ----------
    parameters : dict, optional
        FMU parameters (default: the FMU's defaults).
    state : ndarray, shape (12,), optional
        Operating state (default: hover at the origin, zeros).
    inputs : ndarray, shape (4,), optional
        Operating inputs U1..U4 (default: hover, [m g, 0, 0, 0]).
    delta : float
        Perturbation size.

    Returns
    -------
    A : ndarray, shape (12, 12)
    B : ndarray, shape (12, 4)

    Examples
    --------
    >>> A, B = linearize()
    >>> round(float(A[9, 2]), 6)      # d x_ddot / d theta = g [m/s^2]
    9.81
    """
    parameters = dict(parameters or {})
    file = _FmuFile(fmu_path if fmu_path is not None else default_fmu())
    try:
        file.check_parameters(parameters)
        mass = parameters.get("m", file.variables["m"].start)
        gravity = parameters.get("g", file.variables["g"].start)
        x0 = np.zeros(12) if state is None else np.asarray(state, dtype=float)
        u0 = np.array([float(mass) * float(gravity), 0, 0, 0]) if inputs is None else np.asarray(inputs, float)
        _check_vector("state", x0, 12)
        _check_vector("inputs", u0, 4)
        md = file.description
        log = _LogCapture()
        callbacks = _callbacks(log)
        model = FMU2Model(guid=md.guid, unzipDirectory=file.unzip_dir,
                          modelIdentifier=md.modelExchange.modelIdentifier, instanceName="linearize")
        model.instantiate(callbacks=callbacks)
        try:
            for name, value in parameters.items():
                vr = file.variables[name].valueReference
                if isinstance(value, bool):
                    model.setBoolean([vr], [value])
                else:
                    model.setReal([vr], [float(value)])
            model.setupExperiment(startTime=0.0)
            model.enterInitializationMode()
            model.exitInitializationMode()
            model.newDiscreteStates()
            model.enterContinuousTimeMode()
            input_vrs = [file.variable(n).valueReference for n in INPUT_NAMES]
            xbuf = np.zeros(12)
            dxbuf = np.zeros(12)
            xptr = xbuf.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
            dxptr = dxbuf.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

            def derivatives(x: np.ndarray, u: np.ndarray) -> np.ndarray:
                model.setReal(input_vrs, list(u))
                xbuf[:] = x
                model.setContinuousStates(xptr, 12)
                model.getDerivatives(dxptr, 12)
                return dxbuf.copy()

            A = np.empty((12, 12))
            B = np.empty((12, 4))
            for i in range(12):
                e = np.zeros(12)
                e[i] = delta
                A[:, i] = (derivatives(x0 + e, u0) - derivatives(x0 - e, u0)) / (2 * delta)
            for j in range(4):
                e = np.zeros(4)
                e[j] = delta
                B[:, j] = (derivatives(x0, u0 + e) - derivatives(x0, u0 - e)) / (2 * delta)
            model.terminate()
        except Exception as exc:
            raise PlantError(f"linearising the FMU failed: {exc}; FMU said: {log.last()}") from exc
        finally:
            model.freeInstance()
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
            raise PlantError("linearising the FMU gave non-finite derivatives")
        return A, B
    finally:
        file.cleanup()
