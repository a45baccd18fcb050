"""Shared fixtures: the quadrotor FMU, built once per test session."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def fmu_path(tmp_path_factory) -> Path:
    """Quadrotor.fmu built from this repository into a per-session tmp dir."""
    from fmu.builder import build_fmu

    return build_fmu(tmp_path_factory.mktemp("fmu"))


@pytest.fixture(scope="session")
def fmu_unzipped(fmu_path, tmp_path_factory) -> Path:
    """The session's FMU, extracted once (instances load its binary from here)."""
    from fmpy import extract

    return Path(extract(str(fmu_path), unzipdir=str(tmp_path_factory.mktemp("fmu_unzipped"))))


class FmuLog:
    """FMI logger callback that keeps (status, category, message) of every message."""

    def __init__(self) -> None:
        self.records: list[tuple[int, str, str]] = []

    def __call__(self, env, instance_name, status, category, message) -> None:
        self.records.append((status, (category or b"").decode(), (message or b"").decode()))

    def errors(self) -> list[str]:
        return [message for status, _, message in self.records if status == 3]  # fmi2Error

    def clear(self) -> None:
        self.records.clear()


@pytest.fixture
def open_fmu(fmu_path, fmu_unzipped):
    """Factory ``open_fmu(kind="cs"|"me", name="quadrotor") -> (fmu, log)``.

    The instance is instantiated with a logger that records every message in
    ``log``; it is freed when the test ends.
    """
    from fmpy import read_model_description
    from fmpy.fmi2 import (FMU2Model, FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE,
                           fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                           fmi2CallbackLoggerTYPE, free)

    description = read_model_description(str(fmu_path))
    opened = []

    def open_instance(kind: str = "cs", name: str = "quadrotor"):
        log = FmuLog()
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(log)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        cls = FMU2Slave if kind == "cs" else FMU2Model
        fmu = cls(guid=description.guid, unzipDirectory=str(fmu_unzipped),
                  modelIdentifier=description.coSimulation.modelIdentifier, instanceName=name)
        fmu.instantiate(callbacks=callbacks)
        fmu._test_callbacks = callbacks  # keep the ctypes callbacks alive with the instance
        opened.append(fmu)
        return fmu, log

    yield open_instance
    for fmu in opened:
        fmu.freeInstance()
