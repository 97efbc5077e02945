"""The API of the issue, checked against the CLI on the same inputs."""

import csv
import io
import math

import numpy as np
import pytest

import stickslip as ss
from conftest import cli_json, json_value

SC = "scenarios/lab-exp-speed12.toml"
WOB = {"operation.wob": 90.0}


def non_timing(d):
    return {k: v for k, v in d.items() if k not in ss.TIMING_KEYS}


def test_timing_keys_are_the_update_wall_and_setup_times():
    assert set(ss.TIMING_KEYS) == {
        "update_time_median_us",
        "update_time_p99_us",
        "update_time_max_us",
        "wall_seconds",
        "setup_seconds",
    }


def test_load_scenario_applies_overrides_and_gives_the_nominal_context():
    sc = ss.load_scenario(SC, overrides=WOB)
    assert sc.name == "lab-exp-speed12" and sc.wob == 90.0 and sc.speed_ref == 12.0
    assert ss.load_scenario(SC, overrides=["operation.wob=90"]).wob == 90.0
    ctx = sc.control_context()
    # Laboratory parameters (10) of the seed paper, as written in the file.
    assert (ctx.J_r, ctx.J_b, ctx.k, ctx.c, ctx.c_r, ctx.c_b, ctx.k_m) == (0.518, 0.0318, 0.073, 0.0001, 0.18, 0.03, 1.0)
    assert ctx.sample_time == 0.01 and ctx.speed_ref == 12.0 and ctx.wob == 90.0
    # T_s,b = mu_s R_b Wob, T_c,b = mu_c R_b Wob at the overridden WOB.
    assert ctx.bit_friction == pytest.approx((0.8 * 0.1 * 90.0, 0.5 * 0.1 * 90.0), rel=1e-15)
    assert ctx.rotary_friction == (4.0, 2.0)
    assert ctx.u_range == (-math.inf, math.inf) and ctx.du_max == math.inf


@pytest.mark.parametrize("controller", [None, "controllers/pid-soft.toml", "controllers/soft-torque.toml"])
def test_metrics_are_those_of_run_json(cli, controller):
    sc = ss.load_scenario(SC, overrides=WOB)
    r = ss.run(sc, controller=controller)
    args = ["run", SC, "--set", "operation.wob=90"] + (["--controller", controller] if controller else [])
    ref = cli_json(cli, *args)
    assert list(r.metrics) == list(ref)  # same keys, same order
    got = {k: json_value(v) for k, v in non_timing(r.metrics).items()}
    assert got == non_timing(ref)  # identical values, bit for bit
    assert r.metrics["status"] == "ok" and r.metrics["scenario"] == "lab-exp-speed12"


def test_trace_columns_are_the_trace_csv(cli, tmp_path):
    sc = ss.load_scenario(SC, overrides=WOB)
    r = ss.run(sc, controller="controllers/pid-soft.toml")
    cli("run", SC, "--set", "operation.wob=90", "--controller", "controllers/pid-soft.toml", "--out", tmp_path)
    (f,) = tmp_path.glob("*.csv")
    rows = list(csv.reader(io.StringIO(f.read_text())))
    header, body = rows[0], rows[1:]
    assert len(body) == len(r.trace["t"])
    for j, name in enumerate(header):
        col = np.array([float(x) for x in (row[j] for row in body)])
        ours = r.trace[name]
        assert isinstance(ours, np.ndarray)
        np.testing.assert_array_equal(ours.astype(np.float64), col, err_msg=name)
    ts = sc.sample_time
    samples = r.trace["t"][~r.trace["event"]]
    # One sample row per Ts from 0 to the duration (t_k = k Ts), events in between.
    np.testing.assert_allclose(samples, np.arange(len(samples)) * ts, rtol=0, atol=1e-9)
    assert samples[-1] == pytest.approx(sc.duration)
    assert r.trace["event"].any()


class ConstantTorque:
    """A Python open loop: the same law as `kind = "open-loop"`."""

    name = "py-open-loop"

    def __init__(self, u):
        self.u = u
        self.calls = 0
        self.ctx = None

    def reset(self, ctx):
        self.ctx = ctx
        self.calls = 0

    def update(self, tick, meas):
        assert tick.k == self.calls and tick.t == pytest.approx(tick.k * self.ctx.sample_time, abs=1e-12)
        self.calls += 1
        return self.u


def test_python_controller_is_called_once_per_sample_and_matches_the_rust_law():
    sc = ss.load_scenario(SC, overrides={**WOB, "controller.u": 7.4})
    law = ConstantTorque(7.4)
    r_py = ss.run(sc, controller=law)
    r_rs = ss.run(sc)  # the scenario's open-loop at the same u
    assert law.calls == round(sc.duration / sc.sample_time)
    a, b = non_timing(r_py.metrics), non_timing(r_rs.metrics)
    assert a.pop("controller") == "py-open-loop" and b.pop("controller") == "open-loop"
    assert a == b
    for k in r_rs.trace:
        np.testing.assert_array_equal(r_py.trace[k], r_rs.trace[k], err_msg=k)


def test_measurements_are_what_the_sensors_give():
    seen = []

    class Probe:
        def reset(self, ctx):
            pass

        def update(self, tick, meas):
            seen.append((tick.t, meas.surface_speed, meas.surface_angle, meas.motor_torque, meas.wob, meas.bit_speed))
            return 9.5201

    sc = ss.load_scenario(SC, overrides={"sim.duration": 5.0, "sim.window": [0.0, 5.0]})
    r = ss.run(sc, controller=Probe())
    tr = r.trace
    rows = ~tr["event"]
    t, w_r, phi_r, t_m = tr["t"][rows], tr["w_r"][rows], tr["phi_r"][rows], tr["t_m"][rows]
    assert len(seen) == 500
    for i, (ts, w, phi, tm, wob, wb) in enumerate(seen):
        assert ts == t[i] and w == w_r[i] and phi == phi_r[i]  # noiseless sensors read the state
        assert tm == (0.0 if i == 0 else t_m[i - 1])  # the torque applied during the last interval
        assert wob == 100.0 and wb is None  # no downhole sensor in this scenario


def test_bench_rows_have_the_columns_and_values_of_benchmark_csv(cli, tmp_path):
    ctrls = ["controllers/pid-soft.toml", "controllers/soft-speed.toml"]
    cli("bench", "--scenarios", SC, "--controllers", *ctrls, "--out", tmp_path, "--jobs", "2")
    ref = list(csv.DictReader(io.StringIO((tmp_path / "benchmark.csv").read_text())))
    rows = ss.bench([SC], ctrls, jobs=2)
    assert [list(r) for r in rows] == [list(ref[0])] * len(ref)
    assert [(r["scenario"], r["controller"]) for r in rows] == [
        ("lab-exp-speed12", "baseline"),
        ("lab-exp-speed12", "pid-soft"),
        ("lab-exp-speed12", "soft-speed"),
    ]

    def as_csv(v):
        if v is None:
            return ""
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, list):
            return "; ".join(v)
        if isinstance(v, float):
            return repr(v) if math.isfinite(v) else {math.inf: "inf", -math.inf: "-inf"}.get(v, "NaN")
        return str(v)

    for ours, theirs in zip(rows, ref):
        for k in non_timing(ours):
            a, b = as_csv(ours[k]), theirs[k]
            if isinstance(ours[k], float) and math.isfinite(ours[k]):
                assert float(b) == ours[k], k  # same number (Rust and Python print floats differently)
            else:
                assert a == b, k


def test_bench_mixes_files_directories_and_python_objects():
    sc = ss.load_scenario(SC, overrides={**WOB, "controller.u": 7.4})
    rows = ss.bench([sc, "scenarios/lab-coulomb-speed12.toml"], ["controllers/pid-soft.toml", ConstantTorque(7.4)])
    assert [r["controller"] for r in rows] == ["baseline", "pid-soft", "py-open-loop"] * 2
    # Each run got a fresh copy: the Python open loop equals the scenario's open loop at u = 7.4.
    base, py = non_timing(rows[0]), non_timing(rows[2])
    base.pop("controller"), py.pop("controller")
    assert base == py
    # And a bench row equals ss.run on the same pair.
    single = non_timing(ss.run(sc, controller="controllers/pid-soft.toml").metrics)
    assert {k: rows[1][k] for k in single} == single
    many = ss.bench(["scenarios/"], ["controllers/pid-soft.toml"], jobs=2)
    assert len(many) == 2 * len({r["scenario"] for r in many})


def test_readme_example_runs(tmp_path, capsys):
    """The example of python/README.md, as written, with the bench's directories cut to
    one scenario and one controller file (the full matrix takes a minute)."""
    import pathlib
    import shutil

    text = (pathlib.Path(__file__).parents[1] / "README.md").read_text()
    code = text.split("```python\n", 1)[1].split("```", 1)[0]
    (tmp_path / "sc").mkdir()
    (tmp_path / "ct").mkdir()
    shutil.copy(SC, tmp_path / "sc")
    shutil.copy("controllers/pid-soft.toml", tmp_path / "ct")
    assert '"scenarios/"' in code and '"controllers/"' in code
    code = code.replace('"scenarios/"', repr(str(tmp_path / "sc"))).replace('"controllers/"', repr(str(tmp_path / "ct")))
    env = {}
    exec(compile(code, "README.md", "exec"), env)
    r, rows = env["r"], env["rows"]
    assert r.metrics["controller"] == "MyLaw" and r.metrics["status"] == "ok"
    assert [x["controller"] for x in rows] == ["baseline", "pid-soft", "MyLaw"]
    # MyLaw holds the slip-equilibrium torque (12) at Wob = 90 N: T_c,r + mu_c R_b Wob + (c_r + c_b) Ω
    # = 2 + 0.5·0.1·90 + 0.21·12 = 9.02 N·m, from the first sample on.
    np.testing.assert_allclose(r.trace["u"][~r.trace["event"]][:-1], 9.02, rtol=1e-12)
    out = capsys.readouterr().out.split()
    assert out[2] == "3" and out[3] == "lab-exp-speed12"


def test_python_controller_commands_the_wob_actuator():
    """(u, wob) drives the hoist of [actuators.wob] (lag 0.5 s, rate 100 N/s, band [30, 100] N)."""
    sc = ss.load_scenario("scenarios/lab-wob-actuator.toml", overrides={"sim.duration": 10.0, "sim.window": [0, 10]})

    class Hoist:
        def __init__(self, wob):
            self.wob = wob

        def update(self, tick, meas):
            return (9.5201, self.wob)

    plain = ss.run(sc)
    same = ss.run(sc, controller=Hoist(None))  # (u, None): the scenario's WOB schedule
    np.testing.assert_array_equal(same.trace["wob"], plain.trace["wob"])
    assert np.all(plain.trace["wob"] == 100.0)
    for target, reached in ((50.0, 50.0), (10.0, 30.0)):  # below the band: clipped to its min
        r = ss.run(sc, controller=Hoist(target))
        rows = ~r.trace["event"]
        w = r.trace["wob"][rows]
        assert np.all(np.diff(w) <= 0.0)  # moves monotonically toward the set-point
        assert np.all(np.abs(np.diff(w)) <= 100.0 * sc.sample_time * (1 + 1e-12))  # rate limit
        assert abs(w[-1] - reached) < 1e-3 * reached  # 0.5 s lag: settled after 10 s
        assert w.min() >= reached - 1e-9


def test_structured_overrides_and_controller_overrides_match_the_cli(cli):
    over = {"sensors.bit_speed": {"delay": 0.1, "noise_std": 0.0}, "sim.window": (100, 200), "sim.duration": 200}
    sc = ss.load_scenario(SC, overrides=over)
    assert sc.has_bit_speed_sensor and sc.control_context().bit_speed_delay == 0.1 and sc.window == (100.0, 200.0)
    r = ss.run(sc, controller="controllers/pid-soft.toml", controller_overrides={"controller.bandwidth": 2.0})
    ref = cli_json(
        cli,
        "run",
        SC,
        "--set",
        "sensors.bit_speed={delay=0.1, noise_std=0.0}",
        "--set",
        "sim.window=[100,200]",
        "--controller",
        "controllers/pid-soft.toml",
        "--set",
        "controller.bandwidth=2.0",
    )
    assert {k: json_value(v) for k, v in non_timing(r.metrics).items()} == non_timing(ref)
    assert r.metrics["ssi"] != ss.run(sc, controller="controllers/pid-soft.toml").metrics["ssi"]
