"""stickslip.gym.StickSlipEnv: a gymnasium.Env stepping stickslip.Simulation one sample
at a time (no thread)."""

import os
import threading
import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

import stickslip as ss  # noqa: E402
from stickslip.gym import ENV_IDS, StickSlipEnv  # noqa: E402

SC = "scenarios/lab-exp-speed12.toml"
SHORT = {"sim.duration": 3.0, "sim.window": [0.0, 3.0]}
TEN = {"sim.duration": 10.0, "sim.window": [0.0, 10.0]}


def test_registered_ids_pass_check_env_without_warnings():
    for env_id in ("stickslip/LabExp12-v0", "stickslip/FieldDownhole-v0"):
        env = gymnasium.make(env_id)
        assert env.spec.id == env_id
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env.unwrapped, skip_render_check=True)
        env.close()
    env = gymnasium.make("stickslip/StickSlip-v0", scenario=SC, overrides=SHORT)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    assert set(ENV_IDS) >= {"stickslip/LabExp12-v0", "stickslip/StickSlip-v0"}


def test_spaces_are_normalised_by_the_plant():
    env = StickSlipEnv(SC, overrides=SHORT)
    assert env.observation_names == ("surface_speed", "surface_torque", "motor_torque", "wob", "speed_ref")
    assert (env.action_space.low[0], env.action_space.high[0]) == (-1.0, 1.0)
    assert (env.observation_space.low[0], env.observation_space.high[0]) == (-10.0, 10.0)
    # Holding input at Ω = 12 rad/s with the exponential law (9), gamma 0.9:
    # (c_r + c_b) Ω + T_c,r + (T_s,r - T_c,r) e^{-0.9 Ω} + T_c,b + (T_s,b - T_c,b) e^{-0.9 Ω}
    hold = 0.21 * 12 + 2.0 + 2.0 * np.exp(-10.8) + 5.0 + 3.0 * np.exp(-10.8)
    assert env.u_hold == pytest.approx(hold, rel=1e-12)
    assert env.u_hold == pytest.approx(9.5201, abs=1e-4)  # the scenario's own open-loop u
    assert env.command(np.array([0.0])) == env.u_hold
    assert env.command(np.array([-1.0])) == 0.0 and env.command(np.array([1.0])) == 2 * env.u_hold
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs, np.array([0, 0, 0, 1, 1], dtype=np.float32))  # from rest, WOB 100 N, ref 12


def run_episode(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rewards = []
    for a in actions:
        obs, r, term, trunc, info = env.step(np.array([a], dtype=np.float32))
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            return np.array(out), np.array(rewards), term, trunc, info
    return np.array(out), np.array(rewards), False, False, {}


def stuck_fraction_per_sample(trace, ts, n):
    """Fraction of each interval [k Ts, (k+1) Ts) with mode_b == 0, from the trace rows."""
    t, stuck = trace["t"], trace["mode_b"] == 0
    dt = np.diff(np.append(t, t[-1]))
    frac = np.zeros(n)
    k = np.minimum((t / ts + 1e-9).astype(int), n - 1)
    np.add.at(frac, k[stuck], dt[stuck])
    return frac / ts


def test_constant_action_episode_is_the_open_loop_run():
    """Stepping a constant action to the end is the scenario's open loop at u = u_hold + a
    u_scale: same trajectory, same metrics; the reward is the documented formula on the
    true bit speed and the exact stuck time of each step."""
    env = StickSlipEnv(SC, overrides=TEN, tracking_weight=2.0, stick_weight=3.0)
    a = np.float32(-0.002)
    u = env.command(np.array([a]))
    n = 1000
    obs, rew, term, trunc, info = run_episode(env, [a] * (n + 5), seed=1)
    assert trunc and not term and len(rew) == n
    ref = ss.run(ss.load_scenario(SC, overrides={**TEN, "controller.u": u}))
    m = {k: v for k, v in info["metrics"].items() if k not in ss.TIMING_KEYS and k != "controller"}
    assert m == {k: ref.metrics[k] for k in m}
    rows = ~ref.trace["event"]
    w_b, w_r = ref.trace["w_b"][rows], ref.trace["w_r"][rows]
    np.testing.assert_array_equal(obs[:, 0], (w_r / 12.0).astype(np.float32))
    e = np.clip((w_b[1:] - 12.0) / 12.0, -1, 1)  # error_clip default 1
    stuck = stuck_fraction_per_sample(ref.trace, 0.01, n)
    expected = -(2.0 * e**2 + 3.0 * stuck)
    np.testing.assert_allclose(rew, expected, rtol=1e-12, atol=1e-15)
    assert (stuck == 1.0).any() and (stuck == 0.0).any()  # the bit starts stuck and breaks free
    # Stuck costs more than slipping slowly: a fully stuck step is -(2 + 3), one slipping
    # just above zero is about -2.
    assert rew[stuck == 1.0].max() == pytest.approx(-5.0) and rew[(stuck == 0.0) & (w_b[1:] < 1.0)].min() > -2.0
    # ... and than slipping at any speed: e is clipped at ±1, so a slipping step costs at
    # most tracking_weight = 2 (the bit here reaches 3 Ω and more in its slip phases).
    assert rew[stuck == 0.0].min() >= -2.0 and (w_b[1:] > 3 * 12.0).any()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([0.0], dtype=np.float32))
    env.close()


def test_seeded_and_deterministic():
    sc = "scenarios/field-downhole-delay.toml"
    over = {"sim.duration": 2.0, "sim.window": [0.0, 2.0]}
    rng = np.random.default_rng(0)
    env = StickSlipEnv(sc, overrides=over)
    acts = rng.uniform(-1, 1, size=50)
    a = run_episode(env, acts, seed=5)
    b = run_episode(StickSlipEnv(sc, overrides=over), acts, seed=5)
    c = run_episode(env, acts, seed=6)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])  # the sensor noise follows the seed
    env.close()


def test_failed_run_terminates():
    env = StickSlipEnv(SC, overrides=SHORT, action_scale=1e12, failure_penalty=50.0)
    env.reset(seed=0)
    term = False
    for _ in range(300):
        _, r, term, trunc, info = env.step(np.array([1.0], dtype=np.float32))
        if term or trunc:
            break
    assert term and r == -50.0 and "diverged" in info["reason"]
    env.close()


def test_no_thread():
    before = threading.active_count(), len(os.listdir("/proc/self/task"))
    env = StickSlipEnv(SC, overrides=SHORT)
    for s in range(5):
        env.reset(seed=s)
        env.step(np.array([0.0], dtype=np.float32))
        assert (threading.active_count(), len(os.listdir("/proc/self/task"))) == before
    env.close()
