"""The quadrotor plant as an FMI 2.0 FMU (Model Exchange and Co-Simulation).

* :mod:`fmu.variables` -- the table of variables (names, value references, units...)
* :mod:`fmu.builder` -- ``build_fmu(out_dir)`` builds ``Quadrotor.fmu``

Command line: ``python -m fmu build [--out DIR]`` and ``python -m fmu table``.
"""
