#!/usr/bin/env python3
"""Studies for RESULTS.md built on ref_sim.py.

    python3 study.py grid        # task 1: (Tsr, Tcr) map for Fig. 3
    python3 study.py ucrit TSR TCR   # task 1: bisection of the critical u values
    python3 study.py uscan TSR TCR   # fine u scan (monotonicity / hysteresis check)
    python3 study.py fig4        # task 2
    python3 study.py refs TSR TCR    # task 3
    python3 study.py timing TSR TCR  # task 5
"""
import json
import sys
import time
from multiprocessing import Pool

import numpy as np

from ref_sim import Sim, case_params, simulate

U3 = (7.3, 7.4, 8.1, 8.3)
EXPECT3 = {7.3: False, 7.4: True, 8.1: True, 8.3: False}


def cls_fig3(args):
    tsr, tcr, u, rtol = args
    p = case_params("fig3", u=u, Tsr=tsr, Tcr=tcr)
    r = simulate(p, T=200.0, rtol=rtol, atol=1e-12)
    c, m = r.classify(100.0, 200.0)
    return (tsr, tcr, u, c, m["stick_frac"], m["mean_wb"])


def grid():
    tsrs = [0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0]
    tcrs = [0.01, 0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0]
    jobs = [(a, b, u, 1e-9) for a in tsrs for b in tcrs if b < a for u in U3]
    with Pool(2) as pool:
        res = pool.map(cls_fig3, jobs)
    table = {}
    for tsr, tcr, u, c, sf, mw in res:
        table.setdefault((tsr, tcr), {})[u] = c
    print("Tsr   Tcr   | " + " ".join(f"{u:>10}" for u in U3) + " | all4")
    good = []
    for (tsr, tcr), d in sorted(table.items()):
        ok = all((d[u] == "stick-slip") == EXPECT3[u] for u in U3)
        if ok:
            good.append((tsr, tcr))
        print(f"{tsr:<5} {tcr:<5} | " + " ".join(f"{d[u]:>10}" for u in U3) + f" | {'OK' if ok else '-'}")
    print("valid pairs:", good)
    json.dump({f"{k[0]},{k[1]}": v for k, v in table.items()}, open("grid_fig3.json", "w"), indent=1)


def is_ss(tsr, tcr, u, rtol=1e-10):
    return cls_fig3((tsr, tcr, u, rtol))[3] == "stick-slip"


def bisect(f, lo, hi, tol=1e-4):
    flo, fhi = f(lo), f(hi)
    assert flo != fhi, (lo, hi, flo, fhi)
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if f(mid) == flo:
            lo = mid
        else:
            hi = mid
    return lo, hi


def ucrit(tsr, tcr):
    for rtol in (1e-10, 1e-12):
        f = lambda u: is_ss(tsr, tcr, u, rtol)
        lo1, hi1 = bisect(f, 7.3, 7.4, 1e-5)
        lo2, hi2 = bisect(f, 8.1, 8.3, 1e-5)
        print(f"rtol={rtol}: lower critical u in [{lo1:.6f}, {hi1:.6f}], upper critical u in [{lo2:.6f}, {hi2:.6f}]")
        for u in (lo1, hi1, lo2, hi2):
            print("   ", cls_fig3((tsr, tcr, u, rtol)))


def uscan(tsr, tcr, a=7.0, b=8.6, n=161):
    us = np.linspace(a, b, n)
    with Pool(2) as pool:
        res = pool.map(cls_fig3, [(tsr, tcr, float(u), 1e-10) for u in us])
    for r in res:
        print(f"u={r[2]:.4f} {r[3]:>10} stick_frac={r[4]:.4f} mean_wb={r[5]:.6f}")


def cls_fig4(args):
    name, kw, rtol = args
    p = case_params(name, **kw)
    r = simulate(p, T=200.0, rtol=rtol, atol=1e-12)
    c, m = r.classify(100.0, 200.0)
    return c, m


def fig4():
    for name in ("fig4-1", "fig4-2", "fig4-3"):
        c, m = cls_fig4((name, {}, 1e-10))
        print(name, c, json.dumps({k: m[k] for k in ("max_wb", "min_wb", "mean_wb", "stick_frac", "period", "n_switches", "mean_wr")}))
    # c_b threshold for case (4)
    cbs = [0.03, 0.035, 0.04, 0.045, 0.05, 0.06, 0.08, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 1.0]
    with Pool(2) as pool:
        res = pool.map(cls_fig4, [("fig4-1", {"cb": cb}, 1e-10) for cb in cbs])
    for cb, (c, m) in zip(cbs, res):
        print(f"  cb={cb}: {c} stick_frac={m['stick_frac']:.4f} mean_wb={m['mean_wb']:.4f} last_switch={m['last_switch']:.3f}")
    for rtol in (1e-10, 1e-12):
        f = lambda cb: cls_fig4(("fig4-1", {"cb": cb}, rtol))[0]
        lo, hi = bisect(f, 0.03, 0.05, 1e-6)
        print(f"rtol={rtol}: stick-slip -> slip c_b threshold in [{lo:.7f}, {hi:.7f}]")
        for cb in (lo, hi):
            c, m = cls_fig4(("fig4-1", {"cb": cb}, rtol))
            print(f"   cb={cb:.7f} {c} stick_frac={m['stick_frac']:.6f} last_switch={m['last_switch']}")
        lo, hi = bisect(f, 0.3, 0.5, 1e-6)
        print(f"rtol={rtol}: slip -> stop c_b threshold in [{lo:.7f}, {hi:.7f}]")
        for cb in (lo, hi):
            c, m = cls_fig4(("fig4-1", {"cb": cb}, rtol))
            print(f"   cb={cb:.7f} {c} stick_frac={m['stick_frac']:.6f} last_switch={m['last_switch']}")


def refs(tsr, tcr):
    out = {}
    for label, name, kw in (("fig3_u7.4", "fig3", dict(u=7.4, Tsr=tsr, Tcr=tcr)), ("fig4_1", "fig4-1", {})):
        for rtol, atol in ((1e-10, 1e-12), (1e-12, 1e-12), (1e-12, 1e-14)):
            p = case_params(name, **kw)
            sim = Sim(p, rtol=rtol, atol=atol, max_step=0.05)
            r = sim.run(200.0)
            m = r.bit_metrics(100.0, 200.0)
            keys = ("max_wb", "min_wb", "mean_wb", "stick_frac", "period", "n_stick_onsets", "n_switches",
                    "first_bit_breakaway", "first_bit_stick", "mean_wr")
            out[f"{label} rtol={rtol} atol={atol}"] = {k: m[k] for k in keys}
            print(label, rtol, atol, {k: m[k] for k in keys}, "nfev", sim.nfev)
    json.dump(out, open("refs.json", "w"), indent=1)


def timing(tsr, tcr):
    p = case_params("fig3", u=7.4, Tsr=tsr, Tcr=tcr)
    for ms in (0.05, np.inf):
        best = None
        for _ in range(3):
            sim = Sim(p, rtol=1e-8, atol=1e-10, max_step=ms)
            t0 = time.perf_counter()
            r = sim.run(100.0)
            el = time.perf_counter() - t0
            best = el if best is None else min(best, el)
        print(f"max_step={ms}: wall={best:.3f}s nfev={sim.nfev} switches={len(r.switches)} segments={len(r.segments)}")


if __name__ == "__main__":
    cmd = sys.argv[1]
    args = [float(a) for a in sys.argv[2:]]
    globals()[cmd](*args)
