"""The plant as an FMI 2.0 co-simulation FMU (`stickslip fmu`), imported by FMPy.

- open loop: `fmpy.simulate_fmu` of the Fig. 3 u = 7.4 FMU equals `stickslip run` at the
  sample instants (bit speed, modes) and in its window metrics (stick fraction, ...);
- closed loop: a Python PID (the law and the gains of controllers/pid-soft.toml, from
  test_pid.py) stepping the FMU at the scenario's sample time gives the metrics of
  `stickslip run --controller controllers/pid-soft.toml`;
- FMPy's model-description validation; a string scenario's FMU; a WOB-actuator FMU;
- bad use returns fmi2Error with a logged message naming the variable, never a crash.
"""

import json
import math
import pathlib
import subprocess
import tomllib
import types
import zipfile

import numpy as np
import pytest

import fmpy
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.validation import validate_fmu

from conftest import ROOT
from test_pid import PythonPid

FIG3 = "scenarios/paper-fig3-u7.4.toml"
LAB = "scenarios/lab-exp-speed12.toml"
STRING = "scenarios/string-field-3000m.toml"
WOB = "scenarios/lab-wob-actuator.toml"
SHORT = ["sim.duration=60", "sim.window=[30,60]"]  # the closed loop on 60 s: CI time


@pytest.fixture(scope="session")
def build_fmu(cli, tmp_path_factory):
    """`stickslip fmu SCENARIO --set ... --out F.fmu` (the FMU library built first)."""
    subprocess.run(["cargo", "build", "--release", "--quiet", "-p", "stickslip-fmu"], cwd=ROOT, check=True)
    out = tmp_path_factory.mktemp("fmu")
    made = {}

    def build(scenario, *sets):
        key = (scenario, sets)
        if key not in made:
            path = out / f"{pathlib.Path(scenario).stem}-{len(made)}.fmu"
            args = [a for s in sets for a in ("--set", s)]
            info = json.loads(cli("fmu", scenario, *args, "--out", path, "--json").stdout)
            assert info["fmu"] == str(path) and info["fmi_version"] == "2.0"
            made[key] = path
        return made[key]

    return build


def run_csv(cli, tmp_path, scenario, *args):
    """`stickslip run --out` (trace rows) and `--json` (metrics)."""
    metrics = json.loads(cli("run", scenario, *args, "--out", tmp_path, "--json").stdout)
    (csv,) = tmp_path.glob("*.csv")
    data = np.genfromtxt(csv, delimiter=",", names=True)
    return data, metrics


def at_samples(data, times):
    """The trace row at each sample time (the sample row is the last row at its time)."""
    idx = np.searchsorted(data["t"], times, side="right") - 1
    assert np.array_equal(data["t"][idx], times)
    return data[idx]


def window_metrics(time, r, window, speed_ref=None, motor_torque=None):
    """Window metrics from FMU outputs at communication points, exact by construction:
    stuck time and input work are integrals the FMU accumulates, means are angle
    differences, extrema are the FMU's per-step extrema (events and extrema inside
    each step located), the motor torque is held over each step."""
    i0, i1 = np.searchsorted(time, window)
    dur = time[i1] - time[i0]
    d_phi_b = r["phi_b"][i1] - r["phi_b"][i0]
    m = {
        "stick_fraction": (r["bit_stuck_time"][i1] - r["bit_stuck_time"][i0]) / dur,
        "energy": r["energy_input"][i1] - r["energy_input"][i0],
        "bit_speed_mean": d_phi_b / dur,
        "surface_speed_mean": (r["phi_r"][i1] - r["phi_r"][i0]) / dur,
        "bit_speed_max": float(np.max(r["bit_speed_max"][i0 + 1 : i1 + 1])),
        "bit_speed_min": float(np.min(r["bit_speed_min"][i0 + 1 : i1 + 1])),
    }
    m["energy_per_rad"] = m["energy"] / d_phi_b
    m["ssi"] = (m["bit_speed_max"] - m["bit_speed_min"]) / (2.0 * m["bit_speed_mean"])
    if speed_ref is not None:
        m["tracking_error"] = (m["bit_speed_mean"] - speed_ref) / speed_ref
    if motor_torque is not None:
        tm = motor_torque[i0 + 1 : i1 + 1]  # held over (t_{k-1}, t_k]
        dt = np.diff(time[i0 : i1 + 1])
        m["torque_peak"] = float(np.max(np.abs(tm)))
        m["torque_rms"] = math.sqrt(float(np.sum(tm * tm * dt)) / dur)
    return m


def assert_metrics(got, want, tol=1e-9):
    for k, v in got.items():
        assert abs(v - want[k]) <= tol * max(1.0, abs(want[k])), (k, v, want[k])


def test_fig3_constant_input_equals_run(cli, build_fmu, tmp_path):
    fmu = build_fmu(FIG3)
    assert validate_fmu(str(fmu)) == []
    out = ["w_b", "w_r", "phi_b", "phi_r", "mode_b", "bit_stuck_time", "energy_input", "bit_speed_max", "bit_speed_min"]
    u = np.array([(0.0, 7.4)], dtype=[("time", np.float64), ("u", np.float64)])
    r = fmpy.simulate_fmu(str(fmu), stop_time=200.0, output_interval=0.1, input=u, output=out)
    data, metrics = run_csv(cli, tmp_path, FIG3)
    time = r["time"]
    assert len(time) == 2001 and time[-1] == 200.0
    rows = at_samples(data, time)
    for k in ("w_b", "w_r", "phi_b", "phi_r"):
        assert np.max(np.abs(r[k] - rows[k])) <= 1e-9, k
    np.testing.assert_array_equal(r["mode_b"], rows["mode_b"])
    got = window_metrics(time, r, (100.0, 200.0))
    assert_metrics(got, metrics)
    # Fig. 3 (2): the bit sticks periodically at u = 7.4.
    assert 0.5 < got["stick_fraction"] < 0.9 and got["bit_speed_min"] == 0.0


def lab_context(scenario, overrides):
    """The nominal context PythonPid reads, from the scenario file (lab-exp-speed12 has
    no [nominal] table: the true values)."""
    s = tomllib.loads((ROOT / scenario).read_text())
    p, fr, fb, op = s["plant"], s["friction"]["rotary"], s["friction"]["bit"], s["operation"]
    assert "nominal" not in s and "steps" not in op
    ts = s["sim"]["sample_time"]
    return types.SimpleNamespace(
        k=p["k"], J_r=p["J_r"], J_b=p["J_b"], c_r=p["c_r"], c_b=p["c_b"], k_m=p["k_m"], sample_time=ts,
        speed_ref=op["speed_ref"],
        rotary_friction=(fr["T_s"], fr["T_c"]),
        bit_friction=(fb["mu_s"] * op["wob"] * fb["R_b"], fb["mu_c"] * op["wob"] * fb["R_b"]),
        du_max=math.inf, u_min=-math.inf, u_max=math.inf,
    )


def test_closed_loop_python_pid_equals_run(cli, build_fmu, tmp_path):
    fmu = build_fmu(LAB, *SHORT)
    md = fmpy.read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = fmpy.extract(str(fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="pid")
    ctx = lab_context(LAB, SHORT)
    pid = PythonPid(bandwidth=0.5)  # controllers/pid-soft.toml: bandwidth 0.5, the rest default
    pid.reset(ctx)
    names = ["surface_speed", "motor_torque", "w_b", "w_r", "phi_b", "phi_r", "bit_stuck_time", "energy_input",
             "bit_speed_max", "bit_speed_min"]
    refs = [vr[n] for n in names]
    slave.instantiate()
    slave.setupExperiment(startTime=0.0, stopTime=60.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    ts, n = ctx.sample_time, 6000
    rows = [slave.getReal(refs)]
    for k in range(n):
        y = dict(zip(names, rows[-1]))
        u = pid.update(types.SimpleNamespace(speed_ref=ctx.speed_ref),
                       types.SimpleNamespace(surface_speed=y["surface_speed"], motor_torque=y["motor_torque"]))
        slave.setReal([vr["u"]], [u])
        slave.doStep(k * ts, ts)
        rows.append(slave.getReal(refs))
    slave.terminate()
    slave.freeInstance()
    r = {n_: np.array([row[i] for row in rows]) for i, n_ in enumerate(names)}
    time = np.arange(n + 1) * ts

    data, metrics = run_csv(cli, tmp_path, LAB, "--controller", "controllers/pid-soft.toml", *sum((["--set", s] for s in SHORT), []))
    sample = at_samples(data, time)
    for k in ("w_b", "w_r"):
        assert np.max(np.abs(r[k] - sample[k])) <= 1e-9, k
    got = window_metrics(time, r, (30.0, 60.0), speed_ref=ctx.speed_ref, motor_torque=r["motor_torque"])
    assert_metrics(got, metrics)
    assert metrics["bit_sticks"]  # the soft PID leaves the stick-slip: a non-trivial comparison


def test_string_scenario_fmu_runs(cli, build_fmu, tmp_path):
    sets = ("sim.duration=20", "sim.window=[10,20]")
    fmu = build_fmu(STRING, *sets)
    assert validate_fmu(str(fmu)) == []
    md = fmpy.read_model_description(str(fmu))
    names = {v.name for v in md.modelVariables}
    assert "plant.k" not in names and "plant.J_b" in names  # k follows from [string]
    r = fmpy.simulate_fmu(str(fmu), stop_time=20.0, output=["w_b", "w_r", "surface_speed"])
    data, _ = run_csv(cli, tmp_path, STRING, *sum((["--set", s] for s in sets), []))
    rows = at_samples(data, r["time"])
    for k in ("w_b", "w_r"):
        assert np.max(np.abs(r[k] - rows[k])) <= 1e-9 * max(1.0, np.max(np.abs(rows[k]))), k
    assert r["w_r"][-1] > 0.1  # the open-loop torque spins the string up


def test_wob_actuator_fmu_has_the_wob_input(build_fmu):
    fmu = build_fmu(WOB)
    assert validate_fmu(str(fmu)) == []
    md = fmpy.read_model_description(str(fmu))
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    assert inputs == ["u", "wob_command"]
    units = {v.name: v.unit for v in md.modelVariables}
    assert units["wob_command"] == "N" and units["u"] == "N.m" and units["w_b"] == "rad/s"


class Logged:
    """An FMU2Slave of the FIG3 FMU whose log messages are collected."""

    def __init__(self, fmu):
        md = fmpy.read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.messages = []

        def logger(env, name, status, category, message):
            self.messages.append((status, message.decode()))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, s: None)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: None)
        self.cb = cb
        self.md = md
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(fmu)),
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bad")

    def error(self, call):
        """`call` fails with fmi2Error (3) and logs one error message; returns it."""
        before = len(self.messages)
        with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
            call()
        new = self.messages[before:]
        assert [s for s, _ in new] == [3], new
        return new[0][1]


def test_bad_use_is_an_error_status_with_a_message(build_fmu):
    f = Logged(build_fmu(FIG3))
    s, vr = f.slave, f.vr
    s.instantiate(callbacks=f.cb)
    s.setupExperiment(startTime=0.0, stopTime=10.0)
    # An input before initialisation.
    m = f.error(lambda: s.setReal([vr["u"]], [7.0]))
    assert "input u" in m and "initialisation mode" in m
    # Outputs and steps before initialisation.
    assert "fmi2DoStep" in f.error(lambda: s.doStep(0.0, 0.1))
    # A parameter outside its range: named, with the range.
    m = f.error(lambda: s.setReal([vr["plant.J_r"]], [-0.5]))
    assert "plant.J_r = -0.5" in m and "> 0" in m, m
    m = f.error(lambda: s.setReal([vr["friction.bit.mu_s"]], [1.5]))
    assert "friction.bit.mu_s" in m and "(0, 1)" in m
    assert "valueReference 9999" in f.error(lambda: s.setReal([9999], [1.0]))
    # A cross-key rule, checked when initialisation ends: T_c above T_s.
    s.setReal([vr["friction.rotary.T_c"]], [0.5])
    s.enterInitializationMode()
    m = f.error(lambda: s.exitInitializationMode())
    assert "friction.rotary" in m, m
    s.reset()
    # A valid run, then a negative and a zero step size, and a step from the wrong time.
    s.setupExperiment(startTime=0.0, stopTime=10.0)
    s.enterInitializationMode()
    s.setReal([vr["u"]], [7.4])
    s.exitInitializationMode()
    s.doStep(0.0, 0.1)
    assert "communicationStepSize = -0.1" in f.error(lambda: s.doStep(0.1, -0.1))
    assert "communicationStepSize = 0" in f.error(lambda: s.doStep(0.1, 0.0))
    assert "currentCommunicationPoint = 5" in f.error(lambda: s.doStep(5.0, 0.1))
    assert "stopTime" in f.error(lambda: s.doStep(0.1, 20.0))
    # A fixed parameter in step mode, and non-finite inputs.
    assert "fixed" in f.error(lambda: s.setReal([vr["plant.J_b"]], [0.04]))
    assert "must be finite" in f.error(lambda: s.setReal([vr["u"]], [math.nan]))
    # The FMU still works after every refused call.
    s.doStep(0.1, 0.1)
    assert s.getReal([vr["w_r"]])[0] > 0.0
    s.terminate()
    s.freeInstance()


def test_a_parameter_changes_the_plant(build_fmu):
    """A start parameter is applied as the scenario override it names: operation.wob =
    50 N halves the bit's friction torques, so the bit breaks free earlier than at 100 N."""
    fmu = build_fmu(FIG3)
    out = ["w_b", "bit_stuck_time"]
    base = fmpy.simulate_fmu(str(fmu), stop_time=20.0, output=out)
    light = fmpy.simulate_fmu(str(fmu), stop_time=20.0, output=out, start_values={"operation.wob": 50.0})
    assert light["bit_stuck_time"][-1] < base["bit_stuck_time"][-1]


def test_guid_mismatch_is_refused(build_fmu, tmp_path):
    """The model description and the resources must come from the same build."""
    fmu = build_fmu(FIG3)
    d = pathlib.Path(fmpy.extract(str(fmu)))
    md = fmpy.read_model_description(str(fmu))
    f = Logged(fmu)
    slave = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=str(d),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="guid")
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave.instantiate(callbacks=f.cb)
    assert any("fmuGUID" in m and "does not match" in m for _, m in f.messages), f.messages


def test_fmu_archive_layout(build_fmu):
    fmu = build_fmu(FIG3)
    with zipfile.ZipFile(fmu) as z:
        assert z.testzip() is None  # every CRC-32 checks
        names = z.namelist()
        md = fmpy.read_model_description(str(fmu))
        assert names == ["modelDescription.xml", f"binaries/linux64/{md.coSimulation.modelIdentifier}.so",
                         "resources/scenario.toml", "resources/stickslip-fmu.toml"]
        assert z.read("resources/scenario.toml") == (ROOT / FIG3).read_bytes()


def test_readme_fmpy_example_runs(cli, build_fmu, capsys):
    """The README's FMPy example, as written, on the FMU its `sh` line builds."""
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Use the plant in Simulink / OpenModelica / FMPy", 1)[1].split("\n## ", 1)[0]
    sh = section.split("```sh\n", 1)[1].split("```", 1)[0].split()
    assert sh[:4] == ["cargo", "run", "--release", "--"] and sh[-2] == "--out"
    cli(*sh[4:])  # the same command on the built CLI
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    exec(compile(code, "README.md", "exec"), {})
    printed = capsys.readouterr().out
    line = next(l for l in printed.splitlines() if l.startswith("stick fraction"))
    assert abs(float(line.split(":")[1].split("#")[0]) - 0.7719292756192094) < 1e-9, line


def fmu_loop(fmu, law, n, ts, outputs):
    """Steps `fmu` n times by ts with `law(k, y) -> (u, wob or None)`, y the outputs read
    at t_k; returns the outputs at t_0 .. t_n."""
    md = fmpy.read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(fmu)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="loop")
    refs = [vr[o] for o in outputs]
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    rows = [dict(zip(outputs, slave.getReal(refs)))]
    for k in range(n):
        u, wob = law(k, rows[-1])
        slave.setReal([vr["u"]], [u])
        if wob is not None:
            slave.setReal([vr["wob_command"]], [wob])
        slave.doStep(k * ts, ts)
        rows.append(dict(zip(outputs, slave.getReal(refs))))
    slave.terminate()
    slave.freeInstance()
    return {o: np.array([r[o] for r in rows]) for o in outputs}


class Recorder:
    """A Python controller for the stickslip package's loop: records what it measures."""

    def __init__(self, law, fields):
        self.law, self.fields, self.seen = law, fields, []

    def update(self, tick, meas):
        y = {f: getattr(meas, f) for f in self.fields}
        self.seen.append(y)
        u, wob = self.law(tick.k, y)
        return u if wob is None else (u, wob)


def test_delayed_noisy_bit_speed_is_what_the_loop_measures(build_fmu):
    """field-downhole-delay: bit speed over a 4 s telemetry delay with noise 0.05 rad/s
    (seed 5). The FMU's bit_speed_measured at each sample is the reading a controller in
    stickslip's own loop gets, to the bit: same delay queue, same noise sequence."""
    import stickslip as ss

    sets = ("sim.duration=30", "sim.window=[10,30]")
    sc = ss.load_scenario("scenarios/field-downhole-delay.toml", overrides=list(sets))
    law = lambda k, y: (4310.7 + (50.0 * y["bit_speed"] if k > 100 else 0.0), None)  # uses the reading
    rec = Recorder(law, ["bit_speed", "surface_speed", "surface_torque"])
    r = ss.run(sc, controller=rec)
    fmu = build_fmu("scenarios/field-downhole-delay.toml", *sets)
    names = {"bit_speed": "bit_speed_measured", "surface_speed": "surface_speed", "surface_torque": "string_torque"}
    f = fmu_loop(fmu, lambda k, y: law(k, {a: y[b] for a, b in names.items()}), 600, 0.05, list(names.values()) + ["w_b"])
    for a, b in names.items():
        np.testing.assert_array_equal(f[b][:600], [y[a] for y in rec.seen], err_msg=a)
    # The true state: the trace's sample row is written after the new command is applied,
    # the FMU's output before (the importer reads, then sets): where the command changes
    # the event solver restarts from its dense output, a difference ~1e-10 rad/s.
    sample = ~r.trace["event"].astype(bool)
    np.testing.assert_allclose(f["w_b"], r.trace["w_b"][sample], rtol=0, atol=1e-9)
    # The reading lags the true speed by the delay: 4 s = 80 samples (noise 0.05 rad/s).
    lag = f["bit_speed_measured"][200:600] - f["w_b"][120:520]
    assert np.std(lag) < 0.1 and np.max(np.abs(f["bit_speed_measured"][200:600] - f["w_b"][200:600])) > 0.5


def test_wob_command_drives_the_hoist_as_in_the_loop(build_fmu):
    """lab-wob-actuator: a WOB set-point stepped to 40 N at t = 5 s through the FMU's
    wob_command gives the trajectory of the same command in stickslip's loop (hoist lag,
    rate limit and band included), at every sample."""
    import stickslip as ss

    sets = ("sim.duration=20", "sim.window=[10,20]")
    sc = ss.load_scenario(WOB, overrides=list(sets))
    law = lambda k, y: (9.5201, 100.0 if k < 500 else 40.0)
    r = ss.run(sc, controller=Recorder(law, ["wob"]))
    f = fmu_loop(build_fmu(WOB, *sets), law, 2000, 0.01, ["wob", "w_b", "w_r"])
    sample = ~r.trace["event"].astype(bool)
    # A trace row holds the WOB in force from the row on; the FMU's `wob` at t_k is the
    # WOB over the step that ended at t_k: one sample apart.
    np.testing.assert_array_equal(f["wob"][1:], r.trace["wob"][sample][:-1])
    for k in ("w_b", "w_r"):
        np.testing.assert_allclose(f[k], r.trace[k][sample], rtol=0, atol=1e-9, err_msg=k)
    assert f["wob"][-1] < 45.0 and f["wob"][400] == 100.0  # the hoist followed the set-point down
