#!/usr/bin/env python3
"""Writes tools/well/aarsnes-shor-reference.csv: the reference scheme of tools/reference/
(the paper's first-order upwind scheme on the Riemann invariants, numpy) on Well A, for
`stickslip report` to print beside its own simulation (reports/aarsnes-shor-2018.md).
The Rust report cannot run Python, so the reference results are committed as this CSV.

Regenerate (repo root; numpy needed, e.g. the test venv target/py-venv):
    target/py-venv/bin/python tools/well/reference_results.py
Cases: scenarios/well-a-startup-{40,60,80}rpm.toml with the paper's band
(velocity_threshold 1.0 rad/s, the files' value), 1,000 cells. Exact friction (threshold 0)
has no counterpart in the paper's scheme: its inclusion acts only below the band, so with
a zero band a resting cell feels sign(0)·f_rat·F_c = 0 and the string starts at once.

Per case, the statistics of the top-drive torque and bit speed are computed from the
samples (every 0.01 s) by the same rules as src/report/aarsnes_shor.rs (`CycleStats`):
the bit is stuck at a sample when |w_bit| < 1e-9 rad/s; first release = first sample
with the bit moving (time, top torque then); first break-off = the first cycle start
(time, top torque then); a cycle starts where the bit leaves a stuck
sample and then slips for more than 1 s; period = mean spacing of the cycle starts in the
scenario's metrics window; swing = mean over those cycles of (max - min) top torque
(without two cycle starts: max - min over the window); peak = the largest top torque
between the first and the second cycle start (over the window when there is none).
"""
import csv
import json
import os
import subprocess
import sys
import tempfile
import tomllib

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
OUT = os.path.join(HERE, "aarsnes-shor-reference.csv")
STUCK = 1e-9
LONG = 1.0


def stats(t, wb, tq, window):
    n = len(t)
    stuck = [abs(w) < STUCK for w in wb]
    first = next((i for i in range(n) if not stuck[i]), None)
    starts = []
    for i in range(1, n):
        if stuck[i - 1] and not stuck[i]:
            j = next((j for j in range(i, n) if stuck[j]), None)
            if j is None or t[j] - t[i] > LONG:
                starts.append(i)
    win = [i for i in starts if window[0] <= t[i] <= window[1]]
    period = (t[win[-1]] - t[win[0]]) / (len(win) - 1) if len(win) >= 2 else float("nan")
    inw = [i for i in range(n) if window[0] <= t[i] <= window[1]]
    if len(win) >= 2:
        swing = sum(max(tq[a:b]) - min(tq[a:b]) for a, b in zip(win, win[1:])) / (len(win) - 1)
    else:
        swing = max(tq[i] for i in inw) - min(tq[i] for i in inw)
    if len(starts) >= 2:
        peak = max(tq[starts[0]:starts[1]])
    else:
        peak = max(tq[i] for i in inw)
    nan = float("nan")
    return dict(
        first_release_s=t[first] if first is not None else nan,
        release_torque_nm=tq[first] if first is not None else nan,
        first_cycle_s=t[starts[0]] if starts else nan,
        first_cycle_torque_nm=tq[starts[0]] if starts else nan,
        cycles=max(len(win) - 1, 0),
        period_s=period,
        swing_nm=swing,
        peak_nm=peak,
    )


def main():
    py = sys.executable
    rows = []
    tmp = tempfile.mkdtemp()
    for rpm in (40, 60, 80):
        scn = os.path.join(ROOT, f"scenarios/well-a-startup-{rpm}rpm.toml")
        sc = tomllib.load(open(scn, "rb"))
        for thr in (1.0,):
            # The reference reads the scenario file: a copy with the threshold set.
            text = open(scn).read()
            key = f"velocity_threshold = {sc['well']['velocity_threshold']}"
            assert key in text, key
            path = os.path.join(tmp, f"{rpm}-{thr}.toml")
            open(path, "w").write(text.replace(key, f"velocity_threshold = {thr}"))
            out = os.path.join(tmp, f"{rpm}-{thr}.csv")
            res = subprocess.run([py, os.path.join(ROOT, "tools/reference/aarsnes_shor.py"), path, "--out", out],
                                 capture_output=True, text=True, check=True)
            info = json.loads(res.stdout)
            r = list(csv.reader(open(out)))[1:]
            t = [float(x[0]) for x in r]
            wb = [float(x[2]) for x in r]
            tq = [float(x[3]) for x in r]
            s = stats(t, wb, tq, sc["sim"]["window"])
            rows.append(dict(scenario=f"well-a-startup-{rpm}rpm", velocity_threshold=thr, cells=info["cells"], **s,
                             cpu_seconds=info["cpu_seconds"]))
            print(rows[-1], file=sys.stderr)
    keys = list(rows[0].keys())
    with open(OUT + ".tmp", "w") as fh:
        fh.write(",".join(keys) + "\n")
        for r in rows:
            fh.write(",".join(f"{r[k]:.6g}" if isinstance(r[k], float) else str(r[k]) for k in keys) + "\n")
    os.replace(OUT + ".tmp", OUT)
    print("wrote", OUT)


if __name__ == "__main__":
    main()
