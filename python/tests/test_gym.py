"""stickslip.gym.StickSlipEnv: a gymnasium.Env stepping the Rust loop one sample at a time."""

import os

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

import stickslip as ss  # noqa: E402
from stickslip.gym import StickSlipEnv  # noqa: E402

SC = "scenarios/lab-exp-speed12.toml"
SHORT = {"sim.duration": 3.0, "sim.window": [0.0, 3.0]}
TEN = {"sim.duration": 10.0, "sim.window": [0.0, 10.0]}


def test_check_env_passes():
    env = StickSlipEnv(SC, overrides=SHORT)
    check_env(env, skip_render_check=True)
    env.close()
    noisy = StickSlipEnv("scenarios/field-downhole-delay.toml", overrides={"sim.duration": 3.0, "sim.window": [0.0, 3.0]})
    check_env(noisy, skip_render_check=True)
    noisy.close()


def test_spaces():
    env = StickSlipEnv(SC, overrides=SHORT)
    assert env.observation_names == ("surface_speed", "surface_torque", "motor_torque", "wob", "speed_ref")
    # Infinite actuator range: u in [0, 2 (T_s,r + T_s,b + (c_r + c_b) Ω) / k_m] = [0, 2 (4 + 8 + 0.21·12)].
    assert env.action_space.low[0] == 0.0
    assert env.action_space.high[0] == pytest.approx(2 * (4.0 + 8.0 + 0.21 * 12.0), rel=1e-6)
    lim = StickSlipEnv("scenarios/lab-actuator-limits.toml", overrides=SHORT)
    assert (lim.action_space.low[0], lim.action_space.high[0]) == (0.0, 8.5)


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


def test_constant_action_episode_is_the_open_loop_run():
    """Stepping with u = 9.5 to the end is the scenario's open loop at u = 9.5: same
    trajectory, same metrics; the reward is the documented formula on the true bit speed."""
    over = {**TEN, "controller.u": 9.5}
    env = StickSlipEnv(SC, overrides=over, tracking_weight=2.0, stick_weight=3.0)
    n = 1000
    obs, rew, term, trunc, info = run_episode(env, [9.5] * (n + 5), seed=1)
    assert trunc and not term and len(rew) == n
    ref = ss.run(ss.load_scenario(SC, overrides=over))
    m = {k: v for k, v in info["metrics"].items() if k not in ss.TIMING_KEYS and k != "controller"}
    assert m == {k: ref.metrics[k] for k in m}
    rows = ~ref.trace["event"]
    w_b, w_r = ref.trace["w_b"][rows], ref.trace["w_r"][rows]
    np.testing.assert_array_equal(obs[:, 0], w_r.astype(np.float32))
    omega = 12.0
    stuck = np.abs(w_b[1:]) < 0.05 * omega
    expected = -(2.0 * ((w_b[1:] - omega) / omega) ** 2 + 3.0 * stuck)
    np.testing.assert_allclose(rew, expected, rtol=1e-12, atol=0)
    assert stuck.any() and (~stuck).any()  # the bit starts stuck and breaks free within 10 s
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([9.5], dtype=np.float32))
    env.close()


def test_seeded_and_deterministic():
    sc = "scenarios/field-downhole-delay.toml"
    over = {"sim.duration": 2.0, "sim.window": [0.0, 2.0]}
    rng = np.random.default_rng(0)
    env = StickSlipEnv(sc, overrides=over)
    acts = rng.uniform(env.action_space.low[0], env.action_space.high[0], size=50)
    a = run_episode(env, acts, seed=5)
    b = run_episode(StickSlipEnv(sc, overrides=over), acts, seed=5)
    c = run_episode(env, acts, seed=6)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])  # the sensor noise follows the seed
    env.close()


def test_failed_run_terminates():
    env = StickSlipEnv(SC, overrides=SHORT, action_range=(0.0, 1e12), failure_penalty=50.0)
    env.reset(seed=0)
    term = False
    for _ in range(300):
        _, r, term, trunc, info = env.step(np.array([1e12], dtype=np.float32))
        if term or trunc:
            break
    assert term and r == -50.0 and "reason" in info
    env.close()


def tasks():
    return len(os.listdir("/proc/self/task"))


def test_reset_and_close_leave_no_thread():
    before = tasks()
    env = StickSlipEnv(SC, overrides=SHORT)
    for s in range(20):
        env.reset(seed=s)
        env.step(np.array([9.0], dtype=np.float32))
    env.close()
    env.close()
    assert tasks() == before
    env2 = StickSlipEnv(SC, overrides=SHORT)
    env2.reset(seed=0)
    del env2  # dropped mid-episode: the worker stops and is joined
    import gc

    gc.collect()
    assert tasks() == before
