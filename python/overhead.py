"""Per-sample overhead of a Python controller in the Rust loop (run from the repo root):

    python python/overhead.py

Runs scenarios/lab-exp-speed12.toml (200 s at Ts = 10 ms: 20 000 samples) open loop at
u = 9.5201 N·m, once with the built-in `open-loop` and once with a trivial Python
controller returning the same constant, `time_updates=False`, best of 7 times; the
difference divided by the number of samples is the cost of one Python call (GIL
re-entry, Tick and Measurement objects, the call, reading the float back). Also prints
the loop's own median of one update (time_updates=True), the cost of one
`Simulation.step` from Python, and the cost of one `env.step` over whole episodes (when
gymnasium is installed), best of 5 episodes: of the registered environment
`stickslip/LabExp12-v0` (200 steps at Ts = 0.1 s, each 10 samples of the plant) and of
lab-exp-speed12 at its own Ts = 10 ms (2,000 steps of one sample each).

All times are the CPU time of the calling thread (`time.thread_time`; every run here
runs on it), so that other processes on a loaded machine do not inflate them.
"""

import os
import sys
import time

# `python python/overhead.py` puts python/ first on sys.path, where the source folder
# python/stickslip (without the compiled extension) would shadow the installed package.
_here = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _here]

import stickslip as ss  # noqa: E402


class Constant:
    def update(self, tick, meas):
        return 9.5201


def best(f, n=7):
    out = []
    for _ in range(n):
        t0 = time.thread_time()
        f()
        out.append(time.thread_time() - t0)
    return min(out)


def main():
    sc = ss.load_scenario("scenarios/lab-exp-speed12.toml")
    samples = round(sc.duration / sc.sample_time)
    t_rs = best(lambda: ss.run(sc, time_updates=False))
    t_py = best(lambda: ss.run(sc, controller=Constant(), time_updates=False))
    med_rs = ss.run(sc).metrics["update_time_median_us"]
    med_py = ss.run(sc, controller=Constant()).metrics["update_time_median_us"]
    print(f"samples per run: {samples}")
    print(f"run CPU time: Rust open-loop {t_rs * 1e3:.1f} ms, Python controller {t_py * 1e3:.1f} ms")
    print(f"Python overhead per sample: {(t_py - t_rs) / samples * 1e6:.2f} us (goal <= 5 us)")
    print(f"loop-timed update median: Rust {med_rs:.2f} us, Python {med_py:.2f} us")
    sim_steps = 2000

    def stepped():
        sim = ss.Simulation(sc)
        for _ in range(sim_steps):
            sim.step(9.5201)

    t_sim = best(stepped, 5)
    print(f"Simulation.step from Python: {t_sim / sim_steps * 1e6:.2f} us per step")
    try:
        import gymnasium
        import numpy as np

        import stickslip.gym  # noqa: F401  (registers the ids)
    except ImportError:
        return
    a = np.array([0.0], dtype=np.float32)
    # The registered id (Ts = 0.1 s: one step holds the action over 10 samples of the
    # scenario's 10 ms) and the scenario at its own Ts = 10 ms (one step = one sample).
    ten_ms = dict(builtin="lab-exp-speed12", overrides={"sim.duration": 20.0, "sim.window": [0.0, 20.0]})
    for label, env in (
        ("stickslip/LabExp12-v0", gymnasium.make("stickslip/LabExp12-v0")),
        ("lab-exp-speed12 at Ts = 10 ms", gymnasium.make("stickslip/StickSlip-v0", **ten_ms)),
    ):
        n = round(env.unwrapped.scenario.duration / env.unwrapped.scenario.sample_time)

        def episode():
            env.reset(seed=0)
            for _ in range(n):
                env.step(a)

        t_env = best(episode, 5)
        env.close()
        print(f"gymnasium env step ({label}, {n} steps per episode): {t_env / n * 1e6:.1f} us per step")

if __name__ == "__main__":
    main()
