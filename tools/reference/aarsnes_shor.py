#!/usr/bin/env python3
"""Independent reference: the numerical scheme of Aarsnes & Shor (2018), section 3, in numpy.

The torsional wave equation per section, J rho w_t = (J G eps)_x... written in the Riemann
invariants alpha = w + c eps (travels down at c) and beta = w - c eps (travels up), with
eps = dphi/dx the twist per metre (strain), is advanced by first-order upwind differences
at a CFL number just below 1; the distributed Coulomb friction enters as a source that
is an inclusion: per cell, the friction torque per metre needed to stop the cell within
the step, clipped to +-F_c, while the cell is slower than omega_threshold, and the
dynamic level f_rat F_c sign(w) above it. Interfaces between sections transmit the
invariants with the impedance ratio (continuity of speed and torque); the top drive is an
inertia J_TD w' = tau_motor - tau_pipe(0) with alpha_0 = 2 w_TD - beta_1 (speed
continuity); the bit end is free (tau = 0) off bottom.

Usage: python3 tools/reference/aarsnes_shor.py SCENARIO.toml [--cells N] [--out CSV]
(N defaults to the scenario's string.elements: the same resolution as stickslip's run)
Reads the sections, survey, friction, J_TD and the PI top drive (kp, ki, setpoint_filter,
speed_ref) from a stickslip well scenario, runs sim.duration, prints JSON with the run's
thread CPU time and the sample series written to --out (t, w_td, w_bit, tau_top, tau_motor).
"""
import argparse
import json
import math
import time
import tomllib

import numpy as np

G_ACC = 9.80665


def inclination(survey, md):
    s = np.array(survey, dtype=float)
    return np.radians(np.interp(md, s[:, 0], s[:, 1]))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario")
    ap.add_argument("--cells", type=int, help="cells for the whole string (default: the scenario's string.elements)")
    ap.add_argument("--out")
    ap.add_argument("--duration", type=float)
    a = ap.parse_args()
    sc = tomllib.load(open(a.scenario, "rb"))
    secs = sc["string"]["sections"]
    well = sc["well"]
    ctl = sc["controller"]
    dt_ctl = sc["sim"]["sample_time"]
    duration = a.duration or sc["sim"]["duration"]
    j_td = sc["plant"]["J_r"]
    mu, frat, wth = well["friction_static"], well["friction_ratio"], well["velocity_threshold"]
    rho_mud = well.get("mud_density", 0.0)
    total = sum(s["length"] for s in secs)
    if a.cells is None:
        a.cells = sc["string"]["elements"]
    # Cells per section by length (at least 2), cell centres in MD.
    cells = [max(2, round(a.cells * s["length"] / total)) for s in secs]
    S = []
    x0 = 0.0
    for s, n in zip(secs, cells):
        od, idd = s["outer_diameter"], s["inner_diameter"]
        jp = math.pi / 32 * (od ** 4 - idd ** 4)
        area = math.pi / 4 * (od ** 2 - idd ** 2)
        c = math.sqrt(s["shear_modulus"] / s["density"])
        dx = s["length"] / n
        xc = x0 + dx * (np.arange(n) + 0.5)
        fc = mu * G_ACC * (s["density"] - rho_mud) * area * od / 2 * np.sin(inclination(well["survey"], xc))
        S.append(dict(n=n, dx=dx, c=c, jp=jp, G=s["shear_modulus"], rho=s["density"], fc=fc,
                      a=np.zeros(n), b=np.zeros(n)))
        x0 += s["length"]
    dt = min(0.99 * s["dx"] / s["c"] for s in S)
    sub = math.ceil(dt_ctl / dt)
    dt = dt_ctl / sub
    kp, ki = ctl["kp"], ctl["ki"]
    tau_f = ctl.get("setpoint_filter", 0.0)
    w_ref = sc["operation"]["speed_ref"]
    w_td, integ, w_sp = 0.0, 0.0, 0.0
    nsteps = int(round(duration / dt_ctl))
    # All cells in one array (vectorised over sections): per-cell c/dx, J rho, F_c.
    cat = lambda key: np.concatenate([np.full(s["n"], s[key]) if np.isscalar(s[key]) else s[key] for s in S])
    nu = dt * cat("c") / cat("dx")
    jrho = cat("jp") * cat("rho")
    fc = cat("fc")
    a_all = np.zeros(sum(cells))
    b_all = np.zeros(sum(cells))
    starts = np.cumsum([0] + cells[:-1])
    ends = np.cumsum(cells) - 1
    z = np.array([s["jp"] * math.sqrt(s["G"] * s["rho"]) for s in S])
    r = z[1:] / z[:-1]
    half_z0 = z[0] / 2
    a_pad = np.zeros(len(a_all) + len(S))  # alpha with one ghost before each section
    b_pad = np.zeros(len(a_all) + len(S))  # beta with one ghost after each section
    ia = np.concatenate([np.arange(st, en + 1) + i + 1 for i, (st, en) in enumerate(zip(starts, ends))])
    ib = np.concatenate([np.arange(st, en + 1) + i for i, (st, en) in enumerate(zip(starts, ends))])
    ga = starts + np.arange(len(S))          # ghost slots of alpha
    gb = ends + np.arange(len(S)) + 1        # ghost slots of beta
    rows = []
    cpu0 = time.thread_time()
    for k in range(nsteps + 1):
        if tau_f > 0:
            w_sp += (1 - math.exp(-dt_ctl / tau_f)) * (w_ref - w_sp)
        else:
            w_sp = w_ref
        tau_m = kp * (w_sp - w_td) + ki * integ
        integ += dt_ctl * (w_sp - w_td)
        tau_top = half_z0 * (a_all[0] - b_all[0])
        rows.append((k * dt_ctl, w_td, 0.5 * (a_all[-1] + b_all[-1]), tau_top, tau_m))
        if k == nsteps:
            break
        for _ in range(sub):
            a_up, b_lo = a_all[ends[:-1]], b_all[starts[1:]]
            a_pad[ia] = a_all
            b_pad[ib] = b_all
            a_pad[ga[0]] = 2 * w_td - b_all[0]
            a_pad[ga[1:]] = (2 * a_up - (1 - r) * b_lo) / (1 + r)
            b_pad[gb[:-1]] = ((1 - r) * a_up + 2 * r * b_lo) / (1 + r)
            b_pad[gb[-1]] = a_all[-1]
            da = a_pad[ia] - a_pad[ia - 1]
            db = b_pad[ib + 1] - b_pad[ib]
            w = 0.5 * (a_all + b_all)
            need = (a_all - nu * da + b_all + nu * db) * (0.5 / dt) * jrho
            f = np.where(np.abs(w) < wth, np.clip(need, -fc, fc), np.sign(w) * fc * frat)
            src = dt * f / jrho
            a_all = a_all - nu * da - src
            b_all = b_all + nu * db - src
            tau_pipe = half_z0 * (a_all[0] - b_all[0])
            w_td += dt / j_td * (tau_m - tau_pipe)
    cpu = time.thread_time() - cpu0
    if a.out:
        with open(a.out, "w") as fh:
            fh.write("t,w_td,w_bit,tau_top,tau_motor\n")
            for r in rows:
                fh.write(",".join(f"{v:.10g}" for v in r) + "\n")
    print(json.dumps({"cells": sum(cells), "dt": dt, "steps": nsteps * sub, "cpu_seconds": cpu,
                      "simulated_seconds": duration}))


if __name__ == "__main__":
    main()
