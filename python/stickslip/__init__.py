"""stickslip from Python: the Rust workbench's scenarios, engine, metrics and bench.

    import stickslip as ss
    sc = ss.load_scenario("scenarios/lab-exp-speed12.toml", overrides={"operation.wob": 90.0})
    r = ss.run(sc, controller="controllers/pid-soft.toml")
    r.metrics["ssi"], r.metrics["stick_fraction"]      # the keys of `stickslip run --json`
    r.trace["t"], r.trace["w_b"]                        # numpy arrays, the trace CSV's columns

A controller written in Python is any object with ``update(tick, meas)`` returning the
motor command u (or a pair ``(u, wob)`` where the scenario has a WOB actuator), and
optionally ``reset(ctx)``, a ``name`` (str) and ``requires`` (any of "bit_speed",
"speed_ref", "wob_actuator"). The Rust loop calls it once per sample with the same
zero-order hold, sensors, delays, noise and actuator limits as a built-in controller.

``ctx`` (ControlContext) has the nominal plant ``J_r, J_b, k, c, c_r, c_b, k_m``
(also lower-case ``j_r, j_b``), ``rotary_friction`` and ``bit_friction`` ((T_s, T_c),
N·m), ``mu_s, mu_c, r_b``, ``sample_time`` (s), ``speed_ref`` (rad/s or None), ``wob``
(N), ``u_min, u_max, u_range, du_max``, ``bit_speed_delay`` (s or None) and
``wob_actuator`` ((time_constant, rate_limit, min, max) or None).
``tick`` has ``k, t, speed_ref``; ``meas`` has ``surface_speed, surface_angle,
surface_torque, motor_torque, wob, bit_speed`` (None without a downhole sensor).

The loop can also be stepped from Python, one controller sample at a time::

    sim = ss.Simulation("scenarios/paper-fig3-u7.4.toml")
    m = sim.measurement()                # dict: t, k, speed_ref and the sensor readings
    while not sim.done:
        m = sim.step(7.4)                # or sim.step((u, wob)) with a WOB actuator
    sim.metrics()["stick_fraction"], sim.trace["w_b"], sim.truth()["mode_b"]

``stickslip.gym`` wraps it as a Gymnasium environment (ids ``stickslip/LabExp12-v0``, ...).
"""

from __future__ import annotations

import os
from typing import Any, Iterable, List, Optional, Union

from ._stickslip import (  # noqa: F401
    TIMING_KEYS,
    ControlContext,
    Measurement,
    RunResult,
    Scenario,
    Simulation,
    SimulationError,
    Tick,
    __version__,
    builtin_scenario,
    builtin_scenarios,
)
from ._stickslip import bench_rows as _bench_rows
from ._stickslip import load_scenario as _load_scenario
from ._stickslip import run as _run

__all__ = [
    "load_scenario",
    "builtin_scenario",
    "builtin_scenarios",
    "run",
    "Simulation",
    "bench",
    "Scenario",
    "RunResult",
    "ControlContext",
    "Tick",
    "Measurement",
    "SimulationError",
    "TIMING_KEYS",
]

PathLike = Union[str, "os.PathLike[str]"]


def load_scenario(path: PathLike, overrides: Optional[Any] = None) -> Scenario:
    """Load and validate a scenario TOML file.

    ``overrides``: a dict ``{"operation.wob": 90.0, "sim.window": [10, 30]}`` or a list of
    ``"KEY=VALUE"`` strings, applied exactly as the CLI's ``--set``. Bad input raises
    ``ValueError`` with the CLI's message (file, key, line, rule).
    """
    return _load_scenario(os.fspath(path), overrides)


def _scenario(sc: Union[Scenario, PathLike]) -> Scenario:
    return sc if isinstance(sc, Scenario) else load_scenario(sc)


def run(
    scenario: Union[Scenario, PathLike],
    controller: Any = None,
    controller_overrides: Optional[Any] = None,
    time_updates: bool = True,
) -> RunResult:
    """Run one scenario through the engine (what ``stickslip run`` does).

    ``controller``: None (the scenario's own ``[controller]``), a controller file path,
    or a Python controller object (called as is: its state after the run is the final
    state). ``controller_overrides`` apply to a controller file like the CLI's
    ``--set controller.KEY=VALUE``. Returns a RunResult with ``metrics`` (the keys and
    values of ``run --json``; where the JSON has null for a non-finite number the dict
    keeps the float), ``trace`` (numpy arrays: every recorded row, sample rows and event
    rows, ``trace["event"]`` True for the rows between samples; on a string run
    ``trace["w_nodes"]``, the node speeds as a (rows, N + 1) array, the CSV's
    ``w_node_j`` columns), ``summary`` and
    ``warnings``. Raises ValueError on bad input, SimulationError on a failed run, and
    re-raises an exception of a Python controller with its traceback.
    """
    return _run(_scenario(scenario), controller, controller_overrides, time_updates)


def bench(
    scenarios: Iterable[Union[Scenario, PathLike]],
    controllers: Iterable[Any],
    jobs: Optional[int] = None,
) -> List[dict]:
    """Run every scenario x controller; return the rows as dicts with benchmark.csv's
    columns (in its order), in matrix order: for each scenario, the ``baseline`` (the
    scenario's own controller) and then each controller.

    ``scenarios``: scenario files, directories (their ``*.toml``, sorted) or Scenario
    objects. ``controllers``: controller files, directories, or Python controller
    objects (each run gets a ``copy.deepcopy`` of the object, since runs go in
    parallel on ``jobs`` threads; default one per core). A run that fails is a row
    with ``status == "failed"`` and the ``reason``; nothing is written to disk.
    """
    sc = [s if isinstance(s, Scenario) else os.fspath(s) for s in scenarios]
    ct = [os.fspath(c) if isinstance(c, (str, os.PathLike)) else c for c in controllers]
    return _bench_rows(sc, ct, jobs)
