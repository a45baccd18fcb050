"""Build Quadrotor.fmu (FMI 2.0, Model Exchange and Co-Simulation in one binary).

From the variable table in :mod:`fmu.variables` this module generates

* ``modelDescription.xml`` (variables, units, model structure, capabilities),
* the C header ``variables.h`` (value-reference defines, the value reference
  -> ModelData field mapping and the start values) that ``fmi2.c`` includes,

compiles ``src/*.c`` with the system C compiler against the FMI headers that
ship with fmpy, and zips everything, C sources included, into the FMU.

Public API: :func:`build_fmu`, :func:`source_files`, :func:`interface_guid`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import shlex
import shutil
import struct
import subprocess
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path
from typing import Iterable, Sequence
from xml.etree import ElementTree as ET

from . import variables as table
from .variables import MODEL_IDENTIFIER, UNITS, VARIABLES, Unit, Variable

FMU_DIR = Path(__file__).resolve().parent
C_SOURCE_DIR = FMU_DIR / "src"
C_SOURCES = ("model.c", "fmi2.c")  # compilation units, in <SourceFiles>
C_HEADERS = ("model.h",)
GENERATED_HEADER = "variables.h"

MODEL_NAME = "Quadrotor"
MODEL_DESCRIPTION = ("Quadrotor rigid-body model (plus configuration, z up, ZYX Euler angles) "
                     "with rotor mixer, optional saturation and rotor faults")
GENERATION_TOOL = "quadrotor fmu/builder.py"

# Capability flags, written to the XML and hashed into the GUID.
COMMON_CAPABILITIES = {
    "needsExecutionTool": "false",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canNotUseMemoryManagementFunctions": "false",
    "canGetAndSetFMUstate": "true",
    "canSerializeFMUstate": "true",
    "providesDirectionalDerivative": "false",
}
MODEL_EXCHANGE_CAPABILITIES = {
    **COMMON_CAPABILITIES,
    "completedIntegratorStepNotNeeded": "true",
}
CO_SIMULATION_CAPABILITIES = {
    **COMMON_CAPABILITIES,
    "canHandleVariableCommunicationStepSize": "true",
    "canInterpolateInputs": "false",
    "maxOutputDerivativeOrder": "0",
    "canRunAsynchronuously": "false",  # sic: the FMI 2.0 schema spells it so
}

LOG_CATEGORIES = (
    ("logStatusError", "Errors (on by default, independent of loggingOn)"),
    ("logCalls", "Trace of every FMI call (on if loggingOn)"),
)
DEFAULT_EXPERIMENT = {"startTime": "0", "stopTime": "5", "tolerance": "1e-06", "stepSize": "0.001"}

COMPILER_FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra")


# ------------------------------------------------------------------ files


def source_files() -> list[Path]:
    """Every file the FMU is built from (rebuild when any is newer than the FMU)."""
    return ([C_SOURCE_DIR / name for name in C_HEADERS + C_SOURCES]
            + [FMU_DIR / "variables.py", FMU_DIR / "builder.py"])


def fmi_include_dir() -> Path:
    """fmpy's copy of the FMI headers (fmi2Functions.h and friends)."""
    import fmpy

    include_dir = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (include_dir / "fmi2Functions.h").is_file():
        raise FileNotFoundError(f"fmi2Functions.h not found in {include_dir}")
    return include_dir


def platform_dir() -> str:
    """The FMI 2.0 binaries/ folder name for this machine (linux64, darwin64, win64...)."""
    bits = 8 * struct.calcsize("P")
    system = platform.system()
    prefix = {"Linux": "linux", "Darwin": "darwin", "Windows": "win"}.get(system)
    if prefix is None:
        raise RuntimeError(f"unsupported platform {system!r}")
    return f"{prefix}{bits}"


def shared_library_suffix() -> str:
    return {"Darwin": ".dylib", "Windows": ".dll"}.get(platform.system(), ".so")


# ------------------------------------------------------------------- GUID


def interface_guid(variables: Sequence[Variable] = VARIABLES,
                   model_identifier: str = MODEL_IDENTIFIER,
                   units: Sequence[Unit] = UNITS) -> str:
    """A GUID that changes exactly when the FMU interface changes.

    It is a name-based UUID of the model identifier, every field of every
    variable, the units and the capability flags.
    """
    interface = {
        "model_identifier": model_identifier,
        "variables": [dataclasses.asdict(v) for v in variables],
        "units": [dataclasses.asdict(u) for u in units],
        "model_exchange": MODEL_EXCHANGE_CAPABILITIES,
        "co_simulation": CO_SIMULATION_CAPABILITIES,
    }
    canonical = json.dumps(interface, sort_keys=True, separators=(",", ":"))
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "fmi2:" + canonical)) + "}"


# ------------------------------------------------------- table checks


def check_table(variables: Sequence[Variable] = VARIABLES) -> None:
    """Raise ValueError if the table is inconsistent (VRs, names, references)."""
    by_name = {v.name: v for v in variables}
    if len(by_name) != len(variables):
        raise ValueError("variable names are not unique")
    if [v.value_reference for v in variables] != list(range(len(variables))):
        raise ValueError("value references must be 0, 1, 2, ... in table order")
    for v in variables:
        for name in v.depends_on:
            known = by_name.get(name)
            if known is None or not (known.causality == "input" or _is_state(known, variables)):
                raise ValueError(f"{v.name}: depends_on {name!r} is not an input or a state")
        for name in v.parameter_dependencies:
            if name not in by_name or by_name[name].causality != "parameter":
                raise ValueError(f"{v.name}: {name!r} is not a parameter")
        if v.derivative_of is not None and v.derivative_of not in by_name:
            raise ValueError(f"{v.name}: unknown state {v.derivative_of!r}")
    derivatives = [v.derivative_of for v in variables if v.derivative_of]
    if tuple(derivatives) != table.STATE_NAMES:
        raise ValueError("der(...) rows must follow the state-vector order of STATES")


def _is_state(v: Variable, variables: Sequence[Variable]) -> bool:
    return any(d.derivative_of == v.name for d in variables)


# ------------------------------------------------------------------- XML


def _format_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(float(value))


def _units_element(units: Sequence[Unit], used: set[str]) -> ET.Element:
    element = ET.Element("UnitDefinitions")
    for unit in units:
        if unit.name not in used:
            continue
        unit_element = ET.SubElement(element, "Unit", name=unit.name)
        ET.SubElement(unit_element, "BaseUnit", {k: str(e) for k, e in unit.base_units})
        for display_name, factor in unit.display_units:
            ET.SubElement(unit_element, "DisplayUnit", name=display_name, factor=repr(factor))
    return element


def _scalar_variable(v: Variable, index_of: dict[str, int]) -> ET.Element:
    attributes = {"name": v.name, "valueReference": str(v.value_reference),
                  "description": v.description, "causality": v.causality,
                  "variability": v.variability}
    if v.initial is not None:
        attributes["initial"] = v.initial
    element = ET.Element("ScalarVariable", attributes)
    type_attributes = {}
    if v.type == "Real":
        if v.unit is not None:
            type_attributes["unit"] = v.unit
        if v.display_unit is not None:
            type_attributes["displayUnit"] = v.display_unit
        if v.derivative_of is not None:
            type_attributes["derivative"] = str(index_of[v.derivative_of])
        if v.min is not None:
            type_attributes["min"] = _format_value(v.min)
        if v.max is not None:
            type_attributes["max"] = _format_value(v.max)
    if v.start is not None:
        type_attributes["start"] = _format_value(v.start)
    ET.SubElement(element, v.type, type_attributes)
    return element


def _indices(names: Iterable[str], index_of: dict[str, int]) -> str:
    return " ".join(str(i) for i in sorted({index_of[name] for name in names}))


def initial_dependencies(v: Variable, by_name: dict[str, Variable]) -> tuple[str, ...]:
    """Knowns of v in Initialization Mode: parameters, inputs and <state>_0."""
    knowns = list(v.parameter_dependencies)
    for name in v.depends_on:
        knowns.append(name if by_name[name].causality == "input" else f"{name}_0")
    return tuple(knowns)


def _model_structure(variables: Sequence[Variable], index_of: dict[str, int]) -> ET.Element:
    structure = ET.Element("ModelStructure")
    outputs = ET.SubElement(structure, "Outputs")
    for v in variables:
        if v.causality == "output":
            ET.SubElement(outputs, "Unknown", index=str(index_of[v.name]),
                          dependencies=_indices(v.depends_on, index_of))
    derivatives = ET.SubElement(structure, "Derivatives")
    for v in variables:
        if v.derivative_of is not None:
            ET.SubElement(derivatives, "Unknown", index=str(index_of[v.name]),
                          dependencies=_indices(v.depends_on, index_of))
    initial_unknowns = ET.SubElement(structure, "InitialUnknowns")
    by_name = {v.name: v for v in variables}
    for v in variables:  # table order is index order, as the standard requires
        calculated_output = v.causality == "output" and v.initial in ("calculated", "approx")
        if calculated_output or v.derivative_of is not None:
            ET.SubElement(initial_unknowns, "Unknown", index=str(index_of[v.name]),
                          dependencies=_indices(initial_dependencies(v, by_name), index_of))
    return structure


def _interface_element(tag: str, capabilities: dict[str, str]) -> ET.Element:
    element = ET.Element(tag, {"modelIdentifier": MODEL_IDENTIFIER, **capabilities})
    files = ET.SubElement(element, "SourceFiles")
    for name in C_SOURCES:
        ET.SubElement(files, "File", name=name)
    return element


def model_description_xml(variables: Sequence[Variable] = VARIABLES) -> str:
    """The complete modelDescription.xml for the given variable table."""
    check_table(variables)
    index_of = {v.name: i + 1 for i, v in enumerate(variables)}  # 1-based ScalarVariable index
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": MODEL_NAME,
        "guid": interface_guid(variables),
        "description": MODEL_DESCRIPTION,
        "generationTool": GENERATION_TOOL,
        "variableNamingConvention": "structured",
        "numberOfEventIndicators": "0",
    })
    root.append(_interface_element("ModelExchange", MODEL_EXCHANGE_CAPABILITIES))
    root.append(_interface_element("CoSimulation", CO_SIMULATION_CAPABILITIES))
    root.append(_units_element(UNITS, {v.unit for v in variables if v.unit}))
    categories = ET.SubElement(root, "LogCategories")
    for name, description in LOG_CATEGORIES:
        ET.SubElement(categories, "Category", name=name, description=description)
    ET.SubElement(root, "DefaultExperiment", DEFAULT_EXPERIMENT)
    model_variables = ET.SubElement(root, "ModelVariables")
    for v in variables:
        model_variables.append(_scalar_variable(v, index_of))
    root.append(_model_structure(variables, index_of))
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


# --------------------------------------------------------------- C header


def _c_identifier(name: str) -> str:
    """der(phi_dot) -> der_phi_dot"""
    return name.replace("(", "_").replace(")", "")


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_value(v: Variable) -> str:
    if v.type == "Boolean":
        return "true" if v.start else "false"
    return repr(float(v.start))


def variables_header(variables: Sequence[Variable] = VARIABLES) -> str:
    """The generated C header variables.h for the given variable table."""
    check_table(variables)
    causality = {"input": "CAUSALITY_INPUT", "output": "CAUSALITY_OUTPUT",
                 "parameter": "CAUSALITY_PARAMETER", "local": "CAUSALITY_LOCAL"}
    lines = [
        f"/* {GENERATED_HEADER}: generated by fmu/builder.py from fmu/variables.py. "
        "Do not edit. */",
        "#ifndef QUADROTOR_VARIABLES_H",
        "#define QUADROTOR_VARIABLES_H",
        "",
        "#include <stdbool.h>",
        '#include "model.h"',
        "",
        f"#define MODEL_IDENTIFIER {_c_string(MODEL_IDENTIFIER)}",
        f"#define MODEL_GUID {_c_string(interface_guid(variables))}",
        "",
    ]
    lines += [f"#define VR_{_c_identifier(v.name)} {v.value_reference}u" for v in variables]
    lines += [
        f"#define N_VARIABLES {len(variables)}u",
        "",
        "typedef enum { VARIABLE_REAL, VARIABLE_BOOLEAN } VariableType;",
        "typedef enum {",
        "    CAUSALITY_INPUT, CAUSALITY_OUTPUT, CAUSALITY_PARAMETER, CAUSALITY_LOCAL",
        "} VariableCausality;",
        "",
        "typedef struct {",
        "    const char *name;",
        "    VariableType type;",
        "    VariableCausality causality;",
        "    bool is_state_derivative;",
        "    const char *initial_value_parameter; /* states only: the <state>_0 parameter */",
        "} VariableInfo;",
        "",
        "/* Indexed by value reference. */",
        "static const VariableInfo VARIABLE_INFO[N_VARIABLES] = {",
    ]
    states = {v.derivative_of for v in variables if v.derivative_of}
    for v in variables:
        kind = "VARIABLE_BOOLEAN" if v.type == "Boolean" else "VARIABLE_REAL"
        derivative = "true" if v.derivative_of else "false"
        initial = _c_string(f"{v.name}_0") if v.name in states else "NULL"
        lines.append(f"    {{{_c_string(v.name)}, {kind}, {causality[v.causality]}, {derivative}, "
                     f"{initial}}},")
    lines += ["};", ""]
    order = " && ".join(f"{table.c_state_index(name)} == {i}"
                        for i, name in enumerate(table.STATE_NAMES))
    lines += [
        "/* The Model Exchange state vector is md->state: model.h must keep the table's order. */",
        f"typedef char state_order_matches_table[({order}) ? 1 : -1];",
        "",
    ]
    lines += _accessor("double", "real_variable", [v for v in variables if v.type == "Real"])
    lines += _accessor("bool", "boolean_variable", [v for v in variables if v.type == "Boolean"])
    lines += [
        "/* Start values of the inputs and parameters, as in modelDescription.xml. */",
        "static inline void set_start_values(ModelData *md) {",
    ]
    lines += [f"    md->{v.c_field} = {_c_value(v)};" for v in variables if v.start is not None]
    lines += ["}", "", "#endif /* QUADROTOR_VARIABLES_H */", ""]
    return "\n".join(lines)


def _accessor(c_type: str, function: str, rows: Sequence[Variable]) -> list[str]:
    lines = [
        f"/* Address of the ModelData field behind vr, NULL if vr is not a {c_type} variable. */",
        f"static inline {c_type} *{function}(ModelData *md, unsigned int vr) {{",
        "    switch (vr) {",
    ]
    lines += [f"    case VR_{_c_identifier(v.name)}: return &md->{v.c_field};" for v in rows]
    lines += ["    default: return NULL;", "    }", "}", ""]
    return lines


# --------------------------------------------------------------- compile


class BuildError(RuntimeError):
    """The FMU could not be built (no C compiler, a compile error, an unusable output directory)."""


def compile_binary(source_dir: Path, output: Path,
                   extra_flags: Sequence[str] = ()) -> str:
    """Compile the C sources in source_dir into the shared library output.

    Returns the compiler's diagnostics (empty when clean); raises
    BuildError if there is no compiler or compilation fails.
    """
    compiler = shlex.split(os.environ.get("CC", "cc"))  # e.g. CC="gcc -fsanitize=address"
    command = [*compiler, *COMPILER_FLAGS, *extra_flags, f"-I{source_dir}",
               f"-I{fmi_include_dir()}", *(str(source_dir / name) for name in C_SOURCES),
               "-o", str(output), "-lm"]
    try:
        result = subprocess.run(command, capture_output=True, text=True)
    except FileNotFoundError:
        raise BuildError(f"no C compiler: {compiler[0]!r} is not on PATH; install one (gcc or clang) "
                         "or name it in the CC environment variable") from None
    diagnostics = result.stdout + result.stderr
    if result.returncode != 0:
        raise BuildError(f"compilation failed: {' '.join(command)}\n{diagnostics}")
    return diagnostics


def write_sources(source_dir: Path, variables: Sequence[Variable] = VARIABLES) -> None:
    """Copy the C sources to source_dir and generate variables.h next to them."""
    source_dir.mkdir(parents=True, exist_ok=True)
    for name in C_HEADERS + C_SOURCES:
        shutil.copyfile(C_SOURCE_DIR / name, source_dir / name)
    (source_dir / GENERATED_HEADER).write_text(variables_header(variables))


_ZIP_TIMESTAMP = (1980, 1, 1, 0, 0, 0)  # fixed, so equal inputs give equal archives


def _zip_directory(directory: Path, archive: Path) -> None:
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(p for p in directory.rglob("*") if p.is_file()):
            info = zipfile.ZipInfo(path.relative_to(directory).as_posix(), _ZIP_TIMESTAMP)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, path.read_bytes())


def build_fmu(out_dir: "str | os.PathLike[str]" = "build") -> Path:
    """Build Quadrotor.fmu into out_dir (relative to the current directory) and return its path.

    The archive is written next to its final name and then renamed, so a
    reader never sees a half-written FMU.
    """
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BuildError(f"cannot use {str(out_dir)!r} as the output directory: {exc.strerror}") from None
    fmu_path = out_dir / f"{MODEL_IDENTIFIER}.fmu"
    with tempfile.TemporaryDirectory(prefix="quadrotor-fmu-") as tmp:
        root = Path(tmp) / "fmu"
        write_sources(root / "sources")
        (root / "modelDescription.xml").write_text(model_description_xml(), encoding="utf-8")
        binary_dir = root / "binaries" / platform_dir()
        binary_dir.mkdir(parents=True)
        diagnostics = compile_binary(root / "sources",
                                     binary_dir / (MODEL_IDENTIFIER + shared_library_suffix()))
        if diagnostics:
            print(diagnostics, file=sys.stderr)
        partial = out_dir / f".{MODEL_IDENTIFIER}.fmu.{os.getpid()}.part"
        try:
            _zip_directory(root, partial)
            os.replace(partial, fmu_path)
        finally:
            partial.unlink(missing_ok=True)
    return fmu_path.resolve()


# ---------------------------------------------------------------- table


def markdown_table(variables: Sequence[Variable] = VARIABLES) -> str:
    """A Markdown table of all variables: VR, name, causality, unit, start, description."""
    rows = ["| VR | name | causality | unit | start | description |",
            "|---:|---|---|---|---|---|"]
    for v in variables:
        start = "" if v.start is None else _format_value(v.start)
        unit = v.unit or ""
        if v.display_unit:
            unit += f" (display {v.display_unit})"
        description = v.description.replace("|", "\\|")
        rows.append(f"| {v.value_reference} | `{v.name}` | {v.causality} | {unit} | {start} | "
                    f"{description} |")
    return "\n".join(rows) + "\n"
