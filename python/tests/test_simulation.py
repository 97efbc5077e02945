"""stickslip.Simulation: the engine's steppable loop driven from Python."""

import json

import numpy as np
import pytest

import stickslip as ss

FIG3 = "scenarios/paper-fig3-u7.4.toml"
LAB = "scenarios/lab-exp-speed12.toml"


def test_constant_command_gives_the_cli_stick_fraction(cli):
    """Stepping u = 7.4 through paper-fig3-u7.4 is the scenario's own open loop (u = 7.4):
    the same stick fraction as `stickslip run` to 1e-12, and every other metric equal."""
    sim = ss.Simulation(FIG3)
    m0 = sim.measurement()
    assert (m0["t"], m0["k"], m0["surface_speed"], m0["bit_speed"]) == (0.0, 0, 0.0, None)
    steps = 0
    while not sim.done:
        m = sim.step(7.4)
        steps += 1
    assert steps == 2000 and sim.t == 200.0 and m["t"] == 200.0
    ref = json.loads(cli("run", FIG3, "--json").stdout)
    got = sim.metrics()
    assert abs(got["stick_fraction"] - ref["stick_fraction"]) <= 1e-12
    assert 0.1 < got["stick_fraction"] < 0.9  # Fig. 3 (2): periodic sticking
    skip = set(ss.TIMING_KEYS) | {"controller"}
    for k, v in ref.items():
        if k not in skip and v is not None:
            assert got[k] == v, k
    # The trace is the CLI run's: rows at every sample and every mode switch.
    r = ss.run(FIG3)
    for col in ("t", "w_b", "w_r", "u", "mode_b"):
        np.testing.assert_array_equal(sim.trace[col], r.trace[col])


def test_truth_and_measurement_agree_with_the_trace():
    """Mid-run the trace ends at the last sample row (the arrival row is written with the
    next command); at the end its last row is the true plant at t = duration."""
    sim = ss.Simulation(ss.load_scenario(LAB, overrides={"sim.duration": 5.0, "sim.window": [0.0, 5.0]}))
    for _ in range(250):
        m = sim.step(9.5201)
    tv = sim.truth()
    assert tv["t"] == m["t"] == pytest.approx(2.5, abs=1e-12) and sim.trace["t"][-1] < 2.5
    assert tv["w_r"] == m["surface_speed"]  # no noise, no bias on this scenario
    assert tv["u"] == 9.5201 and tv["wob"] == 100.0
    assert 0.0 <= tv["stuck_time"] <= 0.01 + 1e-15
    while not sim.done:
        sim.step(9.5201)
    tr, tv = sim.trace, sim.truth()
    assert tv["t"] == tr["t"][-1] == 5.0
    for k in ("w_b", "w_r", "phi_b", "phi_r", "mode_b", "mode_r", "string_torque", "u", "wob"):
        assert tv[k] == tr[k][-1], k


def test_communication_step_does_not_change_a_constant_command():
    """advance_to with a 0.25 s communication step (not the 0.1 s sample time) under a
    constant command is the same plant trajectory: the same stick fraction to 1e-7 (only
    the solver's restart points differ)."""
    a = ss.Simulation(FIG3)
    while not a.done:
        a.step(7.4)
    b = ss.Simulation(FIG3)
    t = 0.0
    while not b.done:
        t = min(t + 0.25, 200.0)
        b.advance_to(t, 7.4)
    assert b.t == 200.0
    assert abs(a.metrics()["stick_fraction"] - b.metrics()["stick_fraction"]) < 1e-7
    with pytest.raises(ss.SimulationError, match="ended"):
        b.advance_to(201.0, 7.4)
    c = ss.Simulation(FIG3)
    with pytest.raises(ValueError, match="advance_to"):
        c.advance_to(0.0, 7.4)
    with pytest.raises(ValueError, match="advance_to"):
        c.advance_to(250.0, 7.4)


def test_a_wob_command_needs_a_wob_actuator():
    sim = ss.Simulation(LAB)
    with pytest.raises(ValueError, match=r"actuators\.wob"):
        sim.step((9.5, 80.0))
    sim.step((9.5, None))  # a pair with no WOB set-point is just u
    with pytest.raises(ValueError, match="not finite"):
        sim.step(float("nan"))
    with pytest.raises(TypeError, match="step"):
        sim.step("fast")
    hoist = ss.Simulation(ss.load_scenario("scenarios/lab-wob-actuator.toml"))
    for _ in range(50):
        m = hoist.step((9.5201, 50.0))
    assert m["wob"] < 100.0  # the hoist moves toward the set-point

    class WantsWob:
        def update(self, tick, meas):
            return (9.5, 80.0)

    with pytest.raises(ValueError, match=r"no WOB actuator"):
        ss.run(ss.load_scenario(LAB, overrides={"sim.duration": 1.0, "sim.window": [0.0, 1.0]}), controller=WantsWob())


def test_a_failed_run_keeps_its_trace():
    sim = ss.Simulation(LAB)
    with pytest.raises(ss.SimulationError, match="diverged"):
        for _ in range(10000):
            sim.step(1e9)
    assert sim.done and "diverged" in sim.error
    n = len(sim.trace["t"])
    assert n > 1 and sim.trace["t"][-1] <= sim.t
    with pytest.raises(ss.SimulationError, match="failed"):
        sim.step(1.0)
