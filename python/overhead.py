"""Per-sample overhead of a Python controller in the Rust loop (run from the repo root):

    python python/overhead.py

Runs scenarios/lab-exp-speed12.toml (200 s at Ts = 10 ms: 20 000 samples) open loop at
u = 9.5201 N·m, once with the built-in `open-loop` and once with a trivial Python
controller returning the same constant, `time_updates=False`, best of 7 wall times; the
difference divided by the number of samples is the cost of one Python call (GIL
re-entry, Tick and Measurement objects, the call, reading the float back). Also prints
the loop's own CPU-time median of one update (time_updates=True), and the cost of one
`StickSlipEnv.step` over a whole episode (when gymnasium is installed).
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
        t0 = time.perf_counter()
        f()
        out.append(time.perf_counter() - t0)
    return min(out)


def main():
    sc = ss.load_scenario("scenarios/lab-exp-speed12.toml")
    samples = round(sc.duration / sc.sample_time)
    t_rs = best(lambda: ss.run(sc, time_updates=False))
    t_py = best(lambda: ss.run(sc, controller=Constant(), time_updates=False))
    med_rs = ss.run(sc).metrics["update_time_median_us"]
    med_py = ss.run(sc, controller=Constant()).metrics["update_time_median_us"]
    print(f"samples per run: {samples}")
    print(f"run wall time: Rust open-loop {t_rs * 1e3:.1f} ms, Python controller {t_py * 1e3:.1f} ms")
    print(f"Python overhead per sample: {(t_py - t_rs) / samples * 1e6:.2f} us (goal <= 5 us)")
    print(f"loop-timed update median: Rust {med_rs:.2f} us, Python {med_py:.2f} us")
    try:
        import numpy as np
        from stickslip.gym import StickSlipEnv
    except ImportError:
        return
    env = StickSlipEnv(sc)
    a = np.array([9.5201], dtype=np.float32)

    def episode():
        env.reset(seed=0)
        for _ in range(samples):
            env.step(a)

    t_env = best(episode, 3)
    env.close()
    print(f"gymnasium env step (worker-thread loop, channel handoff): {t_env / samples * 1e6:.1f} us per step")


if __name__ == "__main__":
    main()
