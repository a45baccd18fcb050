"""The one table of FMU variables.

Every variable of the Quadrotor FMU is one row of ``VARIABLES``. The builder
generates from this table both ``modelDescription.xml`` and the C header
``variables.h`` (value-reference defines, the value-reference -> ModelData field
mapping and the start values), so adding a variable touches this file only and
the XML and the C code cannot drift apart.

Value references are contiguous from 0 and equal the row position:

====== =====================================================
VR     variables
====== =====================================================
0-11   the 12 states, in the paper's order (outputs)
12-15  Omega1..Omega4 (outputs)
16-19  U1_applied..U4_applied (outputs)
20-23  U1..U4 (inputs)
24-29  Fd_x, Fd_y, Fd_z, Md_x, Md_y, Md_z (inputs)
30-57  parameters (saturate, VR 40, is the only Boolean)
58-69  der(phi)..der(y_dot) (local state derivatives)
====== =====================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Union

MODEL_IDENTIFIER = "Quadrotor"

RAD_TO_DEG = 57.29577951308232  # 180 / pi
RAD_PER_S_TO_RPM = 9.549296585513721  # 60 / (2 pi)


@dataclass(frozen=True)
class Unit:
    """A unit of <UnitDefinitions>: SI base-unit exponents and display units."""

    name: str
    base_units: tuple[tuple[str, int], ...]  # e.g. (("kg", 1), ("m", 1), ("s", -2))
    display_units: tuple[tuple[str, float], ...] = ()  # (name, factor): display = factor * value


UNITS: tuple[Unit, ...] = (
    Unit("rad", (("rad", 1),), (("deg", RAD_TO_DEG),)),
    Unit("rad/s", (("rad", 1), ("s", -1)), (("deg/s", RAD_TO_DEG), ("rpm", RAD_PER_S_TO_RPM))),
    Unit("rad/s2", (("rad", 1), ("s", -2)), (("deg/s2", RAD_TO_DEG),)),
    Unit("m", (("m", 1),)),
    Unit("m/s", (("m", 1), ("s", -1))),
    Unit("m/s2", (("m", 1), ("s", -2))),
    Unit("s", (("s", 1),)),
    Unit("kg", (("kg", 1),)),
    Unit("kg.m2", (("kg", 1), ("m", 2))),
    Unit("N", (("kg", 1), ("m", 1), ("s", -2))),
    Unit("N.m", (("kg", 1), ("m", 2), ("s", -2))),
    Unit("N.s2", (("kg", 1), ("m", 1))),
    Unit("N.m.s2", (("kg", 1), ("m", 2))),
    Unit("1", ()),
)


@dataclass(frozen=True)
class Variable:
    """One FMI 2.0 ScalarVariable and the ModelData field (model.h) it maps to."""

    name: str
    value_reference: int
    causality: str  # "input" | "output" | "parameter" | "local"
    variability: str  # "continuous" | "fixed"
    initial: Optional[str]  # "exact" | "calculated" | None (inputs carry no initial)
    start: Union[float, bool, None]
    unit: Optional[str]
    display_unit: Optional[str]
    description: str
    c_field: str  # member expression of ModelData, e.g. "param.eta[0]"
    type: str = "Real"  # "Real" | "Boolean"
    # Knowns (inputs, states) the value depends on during simulation; this
    # fills the dependencies of ModelStructure/Outputs and /Derivatives.
    depends_on: tuple[str, ...] = ()
    # Parameters the value depends on; together with depends_on (states
    # replaced by their initial-state parameter) this gives the dependencies
    # of ModelStructure/InitialUnknowns.
    parameter_dependencies: tuple[str, ...] = ()
    derivative_of: Optional[str] = None  # state name, for der(...) variables
    min: Optional[float] = None
    max: Optional[float] = None


# (name, unit, display unit, description) of the 12 states, in state-vector order.
STATES: tuple[tuple[str, str, Optional[str], str], ...] = (
    ("phi", "rad", "deg", "Roll angle (ZYX Euler, small-angle rigid-body form)"),
    ("phi_dot", "rad/s", "deg/s", "Roll rate"),
    ("theta", "rad", "deg", "Pitch angle (ZYX Euler)"),
    ("theta_dot", "rad/s", "deg/s", "Pitch rate"),
    ("psi", "rad", "deg", "Yaw angle (ZYX Euler)"),
    ("psi_dot", "rad/s", "deg/s", "Yaw rate"),
    ("z", "m", None, "Altitude, world z axis pointing up"),
    ("z_dot", "m/s", None, "Vertical velocity, world frame"),
    ("x", "m", None, "Position along world x (east)"),
    ("x_dot", "m/s", None, "Velocity along world x (east)"),
    ("y", "m", None, "Position along world y (north)"),
    ("y_dot", "m/s", None, "Velocity along world y (north)"),
)
STATE_NAMES: tuple[str, ...] = tuple(name for name, *_ in STATES)

COMMANDS = ("U1", "U2", "U3", "U4")
# Parameters the applied inputs and rotor speeds depend on (the mixer).
MIXER_PARAMETERS = ("l", "b", "d", "Omega_max", "saturate", "eta1", "eta2", "eta3", "eta4")

# Unit, display unit and knowns of each state derivative, keyed by state name.
_DERIVATIVE_STRUCTURE: dict[str, tuple[str, Optional[str], tuple[str, ...], tuple[str, ...]]] = {
    "phi": ("rad/s", "deg/s", ("phi_dot",), ()),
    "phi_dot": ("rad/s2", "deg/s2", ("theta_dot", "psi_dot", *COMMANDS, "Md_x"),
                ("Ix", "Iy", "Iz", "Jr", *MIXER_PARAMETERS)),
    "theta": ("rad/s", "deg/s", ("theta_dot",), ()),
    "theta_dot": ("rad/s2", "deg/s2", ("phi_dot", "psi_dot", *COMMANDS, "Md_y"),
                  ("Ix", "Iy", "Iz", "Jr", *MIXER_PARAMETERS)),
    "psi": ("rad/s", "deg/s", ("psi_dot",), ()),
    "psi_dot": ("rad/s2", "deg/s2", ("phi_dot", "theta_dot", *COMMANDS, "Md_z"),
                ("Ix", "Iy", "Iz", *MIXER_PARAMETERS)),
    "z": ("m/s", None, ("z_dot",), ()),
    "z_dot": ("m/s2", None, ("phi", "theta", *COMMANDS, "Fd_z"), ("m", "g", *MIXER_PARAMETERS)),
    "x": ("m/s", None, ("x_dot",), ()),
    "x_dot": ("m/s2", None, ("phi", "theta", "psi", *COMMANDS, "Fd_x"),
              ("m", *MIXER_PARAMETERS)),
    "y": ("m/s", None, ("y_dot",), ()),
    "y_dot": ("m/s2", None, ("phi", "theta", "psi", *COMMANDS, "Fd_y"),
              ("m", *MIXER_PARAMETERS)),
}


def c_state_index(name: str) -> str:
    """The model.h index constant of a state: phi_dot -> STATE_PHI_DOT."""
    return "STATE_" + name.upper()


def _state_outputs(first_vr: int) -> list[Variable]:
    return [
        Variable(name, first_vr + i, "output", "continuous", "calculated", None, unit, display,
                 f"{description}; starts at {name}_0", f"state[{c_state_index(name)}]",
                 parameter_dependencies=(f"{name}_0",))
        for i, (name, unit, display, description) in enumerate(STATES)
    ]


def _initial_state_parameters(first_vr: int) -> list[Variable]:
    return [
        Variable(f"{name}_0", first_vr + i, "parameter", "fixed", "exact", 0.0, unit, display,
                 f"Initial value of {name}: {description[0].lower()}{description[1:]}",
                 f"param.initial_state[{c_state_index(name)}]")
        for i, (name, unit, display, description) in enumerate(STATES)
    ]


def _state_derivatives(first_vr: int) -> list[Variable]:
    rows = []
    for i, name in enumerate(STATE_NAMES):
        unit, display, knowns, parameters = _DERIVATIVE_STRUCTURE[name]
        rows.append(Variable(
            f"der({name})", first_vr + i, "local", "continuous", "calculated", None, unit, display,
            f"Time derivative of {name}", f"derivative[{c_state_index(name)}]",
            depends_on=knowns, parameter_dependencies=parameters, derivative_of=name))
    return rows


def _rotor_outputs(first_vr: int) -> list[Variable]:
    return [
        Variable(f"Omega{i + 1}", first_vr + i, "output", "continuous", "calculated", None,
                 "rad/s", "rpm",
                 f"Effective speed of rotor {i + 1}: sign(W)*sqrt(|W|), W = Omega^2 after "
                 f"saturation and eta{i + 1}; negative = reversed ideal rotor",
                 f"actuator.Omega[{i}]", depends_on=COMMANDS,
                 parameter_dependencies=MIXER_PARAMETERS)
        for i in range(4)
    ]


_INPUT_MEANING = ("total thrust", "roll torque", "pitch torque", "yaw torque")
_INPUT_UNITS = ("N", "N.m", "N.m", "N.m")


def _applied_inputs(first_vr: int) -> list[Variable]:
    return [
        Variable(f"U{i + 1}_applied", first_vr + i, "output", "continuous", "calculated", None,
                 _INPUT_UNITS[i], None,
                 f"{_INPUT_MEANING[i].capitalize()} actually applied, after saturation and "
                 "rotor faults", f"actuator.U_applied[{i}]",
                 depends_on=COMMANDS, parameter_dependencies=MIXER_PARAMETERS)
        for i in range(4)
    ]


def _commands(first_vr: int) -> list[Variable]:
    starts = (6.3765, 0.0, 0.0, 0.0)  # hover thrust m*g with the default m and g
    return [
        Variable(f"U{i + 1}", first_vr + i, "input", "continuous", None, starts[i],
                 _INPUT_UNITS[i], None,
                 f"Commanded {_INPUT_MEANING[i]} (before the mixer, saturation and faults)",
                 f"input.U[{i}]")
        for i in range(4)
    ]


def _disturbances(first_vr: int) -> list[Variable]:
    rows = []
    for i, axis in enumerate("xyz"):
        rows.append(Variable(f"Fd_{axis}", first_vr + i, "input", "continuous", None, 0.0, "N",
                             None, f"Disturbance force along world {axis}", f"input.Fd[{i}]"))
    for i, (axis, meaning) in enumerate(zip("xyz", ("roll", "pitch", "yaw"))):
        rows.append(Variable(f"Md_{axis}", first_vr + 3 + i, "input", "continuous", None, 0.0,
                             "N.m", None, f"Disturbance torque about body {axis} ({meaning})",
                             f"input.Md[{i}]"))
    return rows


def _parameter(name, vr, start, unit, description, c_field, *, type="Real", display_unit=None,
               minimum=None, maximum=None) -> Variable:
    return Variable(name, vr, "parameter", "fixed", "exact", start, unit, display_unit,
                    description, c_field, type=type, min=minimum, max=maximum)


def _physical_parameters(first_vr: int) -> list[Variable]:
    return [
        _parameter("m", first_vr, 0.65, "kg", "Mass", "param.m"),
        _parameter("l", first_vr + 1, 0.23, "m", "Arm length, centre of mass to rotor axis",
                   "param.l"),
        _parameter("Ix", first_vr + 2, 7.5e-3, "kg.m2", "Moment of inertia about body x",
                   "param.Ix"),
        _parameter("Iy", first_vr + 3, 7.5e-3, "kg.m2", "Moment of inertia about body y",
                   "param.Iy"),
        _parameter("Iz", first_vr + 4, 1.3e-2, "kg.m2", "Moment of inertia about body z",
                   "param.Iz"),
        _parameter("Jr", first_vr + 5, 6.0e-5, "kg.m2",
                   "Rotor moment of inertia (gyroscopic term), >= 0", "param.Jr", minimum=0.0),
        _parameter("b", first_vr + 6, 3.13e-5, "N.s2",
                   "Thrust coefficient: rotor thrust = b*Omega^2", "param.b"),
        _parameter("d", first_vr + 7, 7.5e-7, "N.m.s2",
                   "Drag coefficient: rotor reaction torque = d*Omega^2", "param.d"),
        _parameter("g", first_vr + 8, 9.81, "m/s2", "Gravitational acceleration", "param.g"),
        _parameter("Omega_max", first_vr + 9, 357.0, "rad/s",
                   "Rotor speed limit used when saturate is true (thrust/weight 2.50)",
                   "param.Omega_max", display_unit="rpm"),
    ]


def _actuator_parameters(first_vr: int) -> list[Variable]:
    rows = [_parameter("saturate", first_vr, False, None,
                       "Clip each Omega_i^2 to [0, Omega_max^2]; false = ideal actuators",
                       "param.saturate", type="Boolean")]
    rows += [_parameter(f"eta{i + 1}", first_vr + 1 + i, 1.0, "1",
                        f"Effectiveness of rotor {i + 1} in [0, 1] (1 healthy, 0 failed)",
                        f"param.eta[{i}]", minimum=0.0, maximum=1.0)
             for i in range(4)]
    rows.append(_parameter("max_step", first_vr + 5, 1e-3, "s",
                           "Largest RK4 substep inside one Co-Simulation doStep",
                           "param.max_step"))
    return rows


VARIABLES: tuple[Variable, ...] = tuple(
    _state_outputs(0)
    + _rotor_outputs(12)
    + _applied_inputs(16)
    + _commands(20)
    + _disturbances(24)
    + _physical_parameters(30)
    + _actuator_parameters(40)
    + _initial_state_parameters(46)
    + _state_derivatives(58)
)

BY_NAME: dict[str, Variable] = {v.name: v for v in VARIABLES}

STATE_VRS: tuple[int, ...] = tuple(BY_NAME[name].value_reference for name in STATE_NAMES)
OUTPUT_NAMES: tuple[str, ...] = tuple(v.name for v in VARIABLES if v.causality == "output")
INPUT_NAMES: tuple[str, ...] = tuple(v.name for v in VARIABLES if v.causality == "input")
PARAMETER_NAMES: tuple[str, ...] = tuple(v.name for v in VARIABLES if v.causality == "parameter")


def variable(name: str) -> Variable:
    """The row of the variable called name (KeyError if there is none)."""
    return BY_NAME[name]


def value_reference(name: str) -> int:
    """The value reference of the variable called name."""
    return BY_NAME[name].value_reference


def start_values() -> dict[str, Union[float, bool]]:
    """Start values of every input and parameter, by name."""
    return {v.name: v.start for v in VARIABLES if v.start is not None}
