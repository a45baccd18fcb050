"""Benchmark of the closed-loop engine: steps per second and overhead per step.

Prints, for a 1 ms communication step:
- the bare engine with a controller that returns a constant U (set inputs,
  doStep, get outputs, logging, divergence checks): microseconds per step;
- the same loop with each of the six controllers: steps per second.

Run: python benchmarks/bench_engine.py [--seconds 10]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

import controllers
import pysim


class ConstantHover:
    name = "constant"

    def __init__(self):
        self.u = np.array([0.65 * 9.81, 0.0, 0.0, 0.0])

    def reset(self, dt=None):
        pass

    def control(self, t, state, reference):
        return self.u


def steps_per_second(controller, scenario, repeats=3):
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        result = pysim.simulate(controller, scenario)
        best = min(best, time.perf_counter() - start)
    if result.status != "ok":
        raise RuntimeError(f"{getattr(controller, 'name', controller)} did not finish: {result.reason}")
    return scenario.steps / best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated time per run [s]")
    args = parser.parse_args()
    scenario = pysim.Scenario("step", pysim.Step(), duration=args.seconds, control_step=1e-3)
    pysim.simulate(ConstantHover(), scenario)  # load and warm up

    rate = steps_per_second(ConstantHover(), pysim.Scenario("hover", pysim.Step(0, 0, 0, 0), args.seconds))
    print(f"engine alone (constant U): {rate:,.0f} steps/s = {1e6 / rate:.2f} us per step "
          "(set inputs + doStep + get outputs + logging + checks)")
    for name in controllers.NAMES:
        rate = steps_per_second(controllers.make(name), scenario)
        print(f"{name:8s} closed loop: {rate:,.0f} steps/s = {1e6 / rate:.1f} us per step")


if __name__ == "__main__":
    main()
