"""A PID written in Python from the law documented in src/control/pid.rs reproduces the
built-in `pid` (controllers/pid-soft.toml: bandwidth 0.5, every other setting default)."""

import math

import numpy as np

import stickslip as ss


class PythonPid:
    """v = T_ff + Kp e + I - Kd d, u = sat(v / k_m), I += Ts (Ki e + (k_m u - v) / T_t),
    d the pole-matched filtered derivative of the measured surface speed."""

    name = "python-pid"
    requires = ["speed_ref"]

    def __init__(self, bandwidth=5.0, derivative=0.1):
        self.bandwidth = bandwidth
        self.derivative = derivative

    def reset(self, ctx):
        self.ctx = ctx
        w_t = math.sqrt(ctx.k * (ctx.J_r + ctx.J_b) / (ctx.J_r * ctx.J_b))  # torsional frequency
        wc = self.bandwidth * w_t
        self.kp = wc * (ctx.J_r + ctx.J_b)
        self.ki = self.kp * wc / 4.0
        self.kd = self.derivative * self.kp / wc
        td = self.kd / self.kp
        tf = max(td / 10.0, ctx.sample_time)
        self.tt = 0.5 * self.kp / self.ki
        self.a = math.exp(-ctx.sample_time / tf)
        self.integral = 0.0
        self.prev = None
        self.d = 0.0

    def update(self, tick, meas):
        ctx = self.ctx
        ts, km = ctx.sample_time, ctx.k_m
        r = tick.speed_ref if tick.speed_ref is not None else ctx.speed_ref
        coulomb = ctx.rotary_friction[1] + ctx.bit_friction[1]
        ff = (ctx.c_r + ctx.c_b) * r + (coulomb if r > 0 else -coulomb if r < 0 else 0.0)
        w = meas.surface_speed
        e = r - w
        if self.kd != 0.0:
            if self.prev is not None:
                self.d = self.a * self.d + (1.0 - self.a) * (w - self.prev) / ts
            self.prev = w
        v = ff + self.kp * e + self.integral - self.kd * self.d
        u = v / km
        if math.isfinite(ctx.du_max):
            du = ctx.du_max * ts
            u_applied = meas.motor_torque / km
            u = min(max(u, u_applied - du), u_applied + du)
        u = min(max(u, ctx.u_min), ctx.u_max)
        self.integral += ts * (self.ki * e + (km * u - v) / self.tt)
        return u


def compare(scenario, overrides):
    sc = ss.load_scenario(scenario, overrides=overrides)
    rust = ss.run(sc, controller="controllers/pid-soft.toml")
    py = ss.run(sc, controller=PythonPid(bandwidth=0.5))
    assert rust.trace["t"].shape == py.trace["t"].shape
    for k in ("t", "w_r", "w_b", "phi_r", "phi_b", "u", "string_torque"):
        a, b = py.trace[k], rust.trace[k]
        scale = max(1.0, float(np.max(np.abs(b))))
        assert np.max(np.abs(a - b)) <= 1e-12 * scale, k
    np.testing.assert_array_equal(py.trace["mode_b"], rust.trace["mode_b"])
    for k in ("ssi", "stick_fraction", "bit_speed_max", "torque_rms", "energy"):
        assert abs(py.metrics[k] - rust.metrics[k]) <= 1e-12 * max(1.0, abs(rust.metrics[k])), k
    return rust, py


def test_python_pid_reproduces_the_rust_pid():
    rust, _ = compare("scenarios/lab-exp-speed12.toml", {"sim.duration": 60.0, "sim.window": [30.0, 60.0]})
    assert rust.metrics["bit_sticks"]  # a soft PID leaves the stick-slip: a non-trivial trajectory


def test_python_pid_reproduces_the_rust_pid_at_the_actuator_limits():
    # Range and rate limits active: the saturation and back-calculation paths are exercised.
    rust, _ = compare("scenarios/lab-actuator-limits.toml", {"sim.duration": 60.0, "sim.window": [30.0, 60.0]})
    assert rust.metrics["time_at_limit"] > 0.0
