"""The closed loop: a controller and the plant FMU, stepped at a fixed communication step.

At each communication point t_k the engine hands the controller the state X(t_k)
and the reference at t_k, writes the returned U (and the disturbance inputs at
t_k) to the FMU, which holds them over [t_k, t_k + h] (zero-order hold), and
steps the FMU. Everything that can be prepared before the loop is: the reference
and the disturbances are sampled on the whole time grid, the log arrays are
allocated for the whole run, and the FMU is called through preallocated buffers.

A run that diverges ends early and comes back with status ``"diverged"``: a
non-finite or refused command, an FMU error (the FMU refuses non-finite states
and inputs), a controller that raises :class:`controllers.ControllerError`, or a
state past the scenario's :class:`DivergenceBounds`. Any other exception from the
controller propagates: it is a bug, not a result.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .plant import Plant, plant as process_plant
from .result import SimulationResult, STATUS_DIVERGED, STATUS_OK
from .scenario import Scenario


def _controller_error_types() -> tuple[type[BaseException], ...]:
    try:
        from controllers.base import ControllerError
    except ImportError:  # pragma: no cover - pysim works without the controllers package
        return ()
    return (ControllerError,)


def simulate(controller, scenario: Scenario, fmu_path: str | Path | None = None,
             plant: Plant | None = None) -> SimulationResult:
    """Run ``controller`` in closed loop with the quadrotor FMU on ``scenario``.

    Parameters
    ----------
    controller : object
        Has ``reset(dt)`` and ``control(t, state, reference) -> U`` (see
        :mod:`controllers.base`): state shape (12,), reference shape (4, 5),
        U shape (4,) [N, N m, N m, N m].
    scenario : Scenario
        Reference, duration, control step, FMU parameters, initial state, disturbances.
    fmu_path : str or Path, optional
        FMU file (default: the one built from this repository).
    plant : Plant, optional
        An already loaded plant to use (default: the process's shared one).

    Returns
    -------
    SimulationResult
        Time series; ``status`` is ``"ok"`` or ``"diverged"`` (then ``reason``).

    Examples
    --------
    >>> import controllers, pysim
    >>> r = pysim.simulate(controllers.make("pid"), pysim.Scenario("step", pysim.Step(), 5.0))
    >>> r.status
    'ok'
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario = {scenario!r}: expected a pysim.Scenario")
    if not callable(getattr(controller, "control", None)) or not callable(getattr(controller, "reset", None)):
        raise TypeError(f"controller = {controller!r}: needs reset() and control(t, state, reference)")
    fmu = plant if plant is not None else process_plant(fmu_path)

    times = scenario.times()
    n = times.size
    h = scenario.control_step
    reference = scenario.reference.sample(times)
    disturbance = scenario.disturbance_samples(times)
    outputs = np.empty((n, fmu.outputs.size))
    # The controller sees read-only views of the log and the reference: it cannot corrupt them.
    states_seen = outputs[:, :12].view()
    states_seen.flags.writeable = False
    reference_seen = reference.view()
    reference_seen.flags.writeable = False
    u_commanded = np.empty((n, 4))

    fmu.start(scenario.parameters, scenario.initial_state_vector(), disturbances=scenario.disturbance is not None)
    controller.reset(dt=h)

    max_tilt = scenario.bounds.max_tilt
    max_error_sq = scenario.bounds.max_position_error ** 2
    controller_errors = _controller_error_types()
    control = controller.control
    step = fmu.step
    fmu_out = fmu.outputs
    fmu_u = fmu.inputs[:4]
    fmu_d = fmu.inputs[4:]
    isfinite = math.isfinite
    disturbed = scenario.disturbance is not None
    status, reason, diverged_at = STATUS_OK, "", None
    n_states, n_commands = n, n  # rows of valid states and commands when the loop ends
    outputs[0] = fmu_out
    for k in range(n):
        t = times[k]
        try:
            u = control(t, states_seen[k], reference_seen[k])
        except controller_errors as exc:
            status, reason, diverged_at = STATUS_DIVERGED, f"controller: {exc}", t
            n_states, n_commands = k + 1, k
            break
        try:
            u_commanded[k] = u
        except (ValueError, TypeError):
            raise TypeError(f"{getattr(controller, 'name', controller)!s}.control returned {u!r} at t = {t:.6g} s; "
                            "expected 4 numbers: U1 [N], U2, U3, U4 [N m]") from None
        if k == n - 1:
            break
        fmu_u[:] = u
        if disturbed:
            fmu_d[:] = disturbance[k]
        if step(t, h) != 0:
            status, diverged_at = STATUS_DIVERGED, t
            n_states, n_commands = k + 1, k + 1
            if all(isfinite(v) for v in u):
                reason = f"FMU error in the step from t = {t:.6g} s: {fmu.log.last()}"
            else:
                reason = f"controller returned a non-finite command U = {list(u)} at t = {t:.6g} s"
            break
        outputs[k + 1] = fmu_out
        phi, theta = fmu_out[0], fmu_out[2]
        ex = fmu_out[8] - reference[k + 1, 0, 0]
        ey = fmu_out[10] - reference[k + 1, 1, 0]
        ez = fmu_out[6] - reference[k + 1, 2, 0]
        if abs(phi) > max_tilt or abs(theta) > max_tilt or ex * ex + ey * ey + ez * ez > max_error_sq:
            status, diverged_at = STATUS_DIVERGED, t + h
            n_states, n_commands = k + 2, k + 1
            reason = (f"state out of bounds at t = {t + h:.6g} s: phi = {math.degrees(phi):.1f} deg, "
                      f"theta = {math.degrees(theta):.1f} deg, position error = "
                      f"{math.sqrt(ex * ex + ey * ey + ez * ez):.3g} m (limits {math.degrees(max_tilt):.0f} deg, "
                      f"{scenario.bounds.max_position_error:g} m)")
            break

    # A last state without a command of its own holds the previous command.
    if n_commands < n_states:
        u_commanded[n_commands:n_states] = u_commanded[n_commands - 1] if n_commands > 0 else fmu.start_inputs
    # The applied inputs and rotor speeds of interval k are read at its end, t_{k+1}.
    actuators = np.empty((n_states, 8))
    actuators[:n_states - 1] = outputs[1:n_states, 12:20]
    actuators[n_states - 1] = outputs[n_states - 1, 12:20] if n_states > 1 else outputs[0, 12:20]
    keep = slice(0, n_states)
    return SimulationResult(
        controller=getattr(controller, "name", type(controller).__name__),
        scenario=scenario.name,
        time=times[keep].copy(),
        states=outputs[keep, :12].copy(),
        reference=reference[keep].copy(),
        u_commanded=u_commanded[keep].copy(),
        u_applied=actuators[:, 4:8],
        rotor_speeds=actuators[:, 0:4],
        disturbance=disturbance[keep].copy(),
        status=status, diverged_at=diverged_at, reason=reason,
        metadata={"control_step": h, "duration": scenario.duration, "parameters": dict(scenario.parameters),
                  "initial_state": dict(scenario.initial_state), "reference": scenario.reference.describe(),
                  "fmu": str(fmu.file.path)},
    )
