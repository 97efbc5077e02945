"""PPO (stable-baselines3, default hyper-parameters) on the registered Gymnasium env
``stickslip/LabExp12-v0``, against the random policy and the open-loop baseline.

Not run in CI (it needs torch, a large download, and minutes of CPU). Set-up, in a
virtual environment of its own, from the repository root::

    python -m venv ../ppo-venv
    ../ppo-venv/bin/pip install stable-baselines3 "maturin>=1.5,<2"
    ../ppo-venv/bin/pip install ./python          # the stickslip package (builds the Rust library)
    ../ppo-venv/bin/python examples/python/ppo_labexp12.py --steps 50000 --seed 0

The env (see ``help(stickslip.gym)``): lab-exp-speed12 (the seed paper's laboratory rig,
exponential slip law at both ends, speed reference Ω = 12 rad/s, from rest), 20 s at a
control interval Ts = 0.1 s (each action held over 10 samples of the rig's 10 ms), so
one episode is 200 steps; action a in [-1, 1] -> motor torque u = u_hold·(1 + a),
u_hold = 9.5201 N·m the torque that holds the slip equilibrium at Ω; reward per step
-(e² + stuck), e = (w_b - Ω)/Ω clipped to ±1, ``stuck`` the fraction of the step the
bit was stuck: 0 is perfect tracking, -1 a bit slipping far from Ω, -2 a stuck bit (the
worst), so an episode's return lies in [-400, 0]. ``--sample-time`` and
``--error-clip`` run other control intervals and clips (same scenario, same 20 s).

The three policies are evaluated on the same episodes (reset seeds ``--eval-seed`` ...
``--eval-seed + episodes - 1``):

- ``ppo``: the trained policy, deterministic (the mean action);
- ``random``: a uniform action in [-1, 1] at every step (``action_space.sample()``,
  seeded by ``--seed``);
- ``open-loop``: a = 0, i.e. u = u_hold = 9.5201 N·m held, the scenario's own
  controller (``[controller] kind = "open-loop", u = 9.5201``): it sticks and slips.

Prints, per policy, the mean and standard deviation of the episode return, the stick
fraction and the mean bit speed over the episode (from ``info["metrics"]``), and the
training's wall time; ``--json`` prints the same as one JSON object.

Measured results and the two earlier env designs on which PPO failed: README.md,
"Reinforcement learning".
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import gymnasium
import numpy as np

import stickslip.gym  # noqa: F401  (registers the ids)

ENV_ID = "stickslip/LabExp12-v0"


def episode(env, policy, seed):
    """One episode with `policy(obs) -> action`; returns (return, metrics)."""
    obs, _ = env.reset(seed=seed)
    total = 0.0
    while True:
        obs, r, terminated, truncated, info = env.step(policy(obs))
        total += r
        if terminated or truncated:
            return total, info.get("metrics", {"status": "failed", "reason": info.get("reason")})


def make_env(sample_time, error_clip=None):
    """The registered env, or lab-exp-speed12 over the same 20 s at another control
    interval and/or with another clip of the relative speed error in the reward."""
    kw = {} if error_clip is None else {"error_clip": error_clip}
    if sample_time is None:
        return gymnasium.make(ENV_ID, **kw)
    over = {"sim.duration": 20.0, "sim.window": [0.0, 20.0], "sim.sample_time": sample_time}
    return gymnasium.make("stickslip/StickSlip-v0", builtin="lab-exp-speed12", overrides=over, **kw)


def evaluate(name, policy, seeds, sample_time, error_clip):
    env = make_env(sample_time, error_clip)
    rets, stick, speed = [], [], []
    for s in seeds:
        ret, m = episode(env, policy, s)
        rets.append(ret)
        stick.append(m.get("stick_fraction", float("nan")))
        speed.append(m.get("bit_speed_mean", float("nan")))
    env.close()
    return {
        "policy": name,
        "episodes": len(seeds),
        "return_mean": float(np.mean(rets)),
        "return_std": float(np.std(rets)),
        "returns": [float(x) for x in rets],
        "stick_fraction_mean": float(np.mean(stick)),
        "bit_speed_mean": float(np.mean(speed)),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=100_000, help="PPO training steps (env steps), default 100000")
    ap.add_argument("--seed", type=int, default=0, help="seed of PPO (network, sampling) and of the random policy")
    ap.add_argument("--eval-episodes", type=int, default=5, help="evaluation episodes per policy, default 5")
    ap.add_argument("--eval-seed", type=int, default=1000, help="reset seed of the first evaluation episode")
    ap.add_argument("--save", default=None, help="save the trained model to this path (.zip)")
    ap.add_argument("--load", default=None, help="evaluate a saved model (.zip) instead of training one")
    ap.add_argument(
        "--checkpoint-every", type=int, default=0, help="also save the model every N steps beside --save (0: never)"
    )
    ap.add_argument(
        "--threads", type=int, default=1,
        help="torch CPU threads, default 1 (the policy is a 64x64 MLP: more threads only add overhead)",
    )
    ap.add_argument(
        "--sample-time", type=float, default=None,
        help="control interval Ts, s (default: the registered env's 0.1 s, 10 samples of the scenario's 10 ms)",
    )
    ap.add_argument(
        "--error-clip", type=float, default=None,
        help="clip of the relative bit-speed error e in the reward (default: the env's 1)",
    )
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    a = ap.parse_args(argv)
    if a.steps < 1 or a.eval_episodes < 1:
        ap.error("--steps and --eval-episodes must be >= 1")

    import torch  # imported late: torch takes seconds to load
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CheckpointCallback

    torch.set_num_threads(a.threads)

    seeds = list(range(a.eval_seed, a.eval_seed + a.eval_episodes))
    env = make_env(a.sample_time, a.error_clip)
    t0 = time.perf_counter()
    if a.load:
        model = PPO.load(a.load, device="cpu")
        a.steps = int(model.num_timesteps)
    else:
        model = PPO("MlpPolicy", env, seed=a.seed, device="cpu", verbose=0)  # default hyper-parameters
        callback = None
        if a.save and a.checkpoint_every > 0:
            stem = os.path.splitext(a.save)[0]
            callback = CheckpointCallback(a.checkpoint_every, os.path.dirname(stem) or ".", os.path.basename(stem))
        model.learn(total_timesteps=a.steps, callback=callback)
        if a.save:
            model.save(a.save)
    wall = time.perf_counter() - t0

    rng_space = make_env(a.sample_time, a.error_clip).action_space
    rng_space.seed(a.seed)
    zero = np.zeros(1, dtype=np.float32)
    results = [
        evaluate("ppo", lambda o: model.predict(o, deterministic=True)[0], seeds, a.sample_time, a.error_clip),
        evaluate("random", lambda o: rng_space.sample(), seeds, a.sample_time, a.error_clip),
        evaluate("open-loop", lambda o: zero, seeds, a.sample_time, a.error_clip),
    ]
    out = {
        "env": ENV_ID,
        "steps": a.steps,
        "sample_time": a.sample_time if a.sample_time is not None else 0.1,
        "error_clip": a.error_clip if a.error_clip is not None else 1.0,
        "seed": a.seed,
        "eval_seeds": seeds,
        "train_wall_seconds": wall,
        "results": results,
    }
    if a.json:
        print(json.dumps(out, indent=2))
    else:
        how = f"loaded from {a.load}" if a.load else f"seed {a.seed}, trained in {wall:.0f} s"
        print(f"{ENV_ID}: PPO (stable-baselines3 defaults), {a.steps} steps, {how}")
        n = round(20.0 / (a.sample_time or 0.1))
        print(f"evaluation: {len(seeds)} episodes (reset seeds {seeds[0]}..{seeds[-1]}) of {n} steps each")
        print(f"{'policy':<10} {'return mean':>12} {'std':>8} {'stick fraction':>15} {'bit speed mean':>15}")
        for r in results:
            print(
                f"{r['policy']:<10} {r['return_mean']:>12.1f} {r['return_std']:>8.1f} "
                f"{r['stick_fraction_mean']:>15.3f} {r['bit_speed_mean']:>12.2f} rad/s"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
