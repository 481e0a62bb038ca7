"""Benchmarks of the controllers, run from the command line (docs/benchmark.md).

- ``python -m sims.bench`` (:mod:`sims.bench.controllers`): the per-step cost of every
  controller on Talos, case by case;
- ``python -m sims.bench.collision``: the cost of collision avoidance;
- :mod:`sims.bench.floor`: the walking step written out by hand (pure Python's floor);
- :mod:`sims.bench.timing`: the shared timing loop, trajectory and machine record.

This module itself holds only the control-step bound, so that behaviours and plots read it
without importing a benchmark.
"""

#: the control-step bound (case (a) of the benchmark, whole control step): median and p95, µs;
#: the simulations' metrics.json say whether their controller stayed within it
CONTROL_STEP_BOUND_US = {"median": 200.0, "p95": 300.0}

__all__ = ["CONTROL_STEP_BOUND_US"]
