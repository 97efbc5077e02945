#!/usr/bin/env python3
"""Independent Python reference simulator for the 2-DOF torsional drillstring
of the seed paper (Navarro-Lopez & Suarez, eqs. (1)-(10)), in the exact
stick/slip limit D_v -> 0.

State x = (phi_r, w_r, phi_b, w_b).  Each inertia i in {r, b} is in a mode
    +1 : slipping forward   T_f,i = +f_i(|w_i|)
    -1 : slipping backward  T_f,i = -f_i(|w_i|)
     0 : stuck              w_i = 0, dw_i/dt = 0, T_f,i = T_e,i
External torques (eq. 6):
    T_e,r = T_m - c (w_r - w_b) - k (phi_r - phi_b) - c_r w_r
    T_e,b =       c (w_r - w_b) + k (phi_r - phi_b) - c_b w_b
Slip laws:  coulomb  f = T_c                                   (eq. 5)
            exp      f = T_c + (T_s - T_c) exp(-gamma |w|)     (eq. 9)
            quot     f = T_c + (T_s - T_c) / (1 + gamma |w|)   (eq. 8)
Transitions (event driven, scipy solve_ivp with terminal events):
    stuck -> slip(sign T_e)   when |T_e| reaches T_s
    slip  -> stuck            when w crosses 0 and |T_e(w=0)| <= T_s
    slip  -> slip(reversed)   when w crosses 0 and |T_e(w=0)| >  T_s
A freshly released / reversed inertia is restarted at w = s*NUDGE (NUDGE=1e-12
rad/s by default) so that (a) the zero-speed event g = s*w is strictly positive
at the restart instant (no re-trigger at t0) and (b) for the decaying laws
(f(0) = T_s, zero initial acceleration) the acceleration is strictly positive
because f decreases with speed.  If, despite that, the zero-speed event fires
within a tiny time of a release while |T_e| >= T_s - tol, the inertia is kept
slipping (re-nudged) instead of re-sticking.

CLI examples:
    python3 ref_sim.py run --case fig3 --u 7.4 --tsr 0.3 --tcr 0.05
    python3 ref_sim.py run --case fig4-1
    python3 ref_sim.py selftest
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field, replace, asdict

import numpy as np
from scipy.integrate import solve_ivp

NUDGE = 1e-12


@dataclass
class Params:
    Jr: float = 0.518
    Jb: float = 0.0318
    k: float = 0.073
    c: float = 0.0001
    cr: float = 0.18
    cb: float = 0.03
    km: float = 1.0
    u: float = 7.4
    Tsr: float = 0.3
    Tcr: float = 0.05
    mus: float = 0.8
    muc: float = 0.5
    Rb: float = 0.1
    Wob: float = 100.0
    law_r: str = "coulomb"  # coulomb | exp | quot
    law_b: str = "coulomb"
    gr: float = 0.9
    gb: float = 0.9
    # optional overrides for single-inertia tests
    single_bit: bool = False  # True: only the bit inertia with friction (k=c=0, table frozen)

    @property
    def Tsb(self):
        return self.mus * self.Wob * self.Rb

    @property
    def Tcb(self):
        return self.muc * self.Wob * self.Rb


def slip_f(law, Ts, Tc, g, aw):
    if law == "coulomb":
        return Tc
    if law == "exp":
        return Tc + (Ts - Tc) * math.exp(-g * aw)
    if law == "quot":
        return Tc + (Ts - Tc) / (1.0 + g * aw)
    raise ValueError(law)


class Sim:
    """Event-driven exact stick/slip simulator."""

    def __init__(self, p: Params, rtol=1e-10, atol=1e-12, max_step=0.05,
                 method="DOP853", energy=False, nudge=NUDGE):
        self.p = p
        self.rtol, self.atol, self.max_step, self.method = rtol, atol, max_step, method
        self.energy = energy
        self.nudge = nudge
        self.nfev = 0
        self.Ts = (p.Tsr, p.Tsb)
        self.Tc = (p.Tcr, p.Tcb)
        self.law = (p.law_r, p.law_b)
        self.gam = (p.gr, p.gb)
        self.Tm = p.km * p.u

    # ---------------------------------------------------------------- physics
    def Te(self, y):
        p = self.p
        phr, wr, phb, wb = y[0], y[1], y[2], y[3]
        spring = p.k * (phr - phb) + p.c * (wr - wb)
        return (self.Tm - spring - p.cr * wr, spring - p.cb * wb)

    def fric(self, i, w, mode):
        """Friction torque of a slipping inertia i in mode (+1/-1)."""
        return mode * slip_f(self.law[i], self.Ts[i], self.Tc[i], self.gam[i], abs(w))

    def rhs_factory(self, modes):
        p = self.p
        mr, mb = modes
        Jr, Jb = p.Jr, p.Jb
        energy = self.energy

        def rhs(t, y):
            self.nfev += 1
            Ter, Teb = self.Te(y)
            wr, wb = y[1], y[3]
            if mr == 0:
                dwr = 0.0
                wr_eff = 0.0
                Pfr = 0.0
            else:
                Tfr = self.fric(0, wr, mr)
                dwr = (Ter - Tfr) / Jr
                Pfr = Tfr * wr
            if mb == 0:
                dwb = 0.0
                Pfb = 0.0
            else:
                Tfb = self.fric(1, wb, mb)
                dwb = (Teb - Tfb) / Jb
                Pfb = Tfb * wb
            if energy:
                Pv = p.c * (wr - wb) ** 2 + p.cr * wr * wr + p.cb * wb * wb
                return np.array([wr, dwr, wb, dwb, Pv, Pfr + Pfb])
            return np.array([wr, dwr, wb, dwb])

        return rhs

    def accel(self, y, modes):
        Ter, Teb = self.Te(y)
        a = []
        for i, (Te, w) in enumerate(((Ter, y[1]), (Teb, y[3]))):
            m = modes[i]
            J = self.p.Jr if i == 0 else self.p.Jb
            a.append(0.0 if m == 0 else (Te - self.fric(i, w, m)) / J)
        return a

    def dTe_stuck(self, y, modes, i):
        """dT_e,i/dt for a stuck inertia i (w_i = 0, dw_i/dt = 0)."""
        p = self.p
        a = self.accel(y, modes)
        if i == 1:   # T_e,b = k(phr-phb) + c(wr-wb) - cb wb
            return p.k * y[1] + p.c * a[0]
        return p.k * y[3] + p.c * a[1]   # T_e,r = Tm - c(wr-wb) - k(phr-phb) - cr wr

    # ---------------------------------------------------------------- events
    def make_events(self, modes):
        evs = []  # list of (callable, kind, inertia)
        for i in (0, 1):
            widx = 1 if i == 0 else 3
            if modes[i] == 0:
                Ts = self.Ts[i]

                def gp(t, y, i=i, Ts=Ts):
                    return self.Te(y)[i] - Ts
                gp.terminal, gp.direction = True, 1.0

                def gm(t, y, i=i, Ts=Ts):
                    return self.Te(y)[i] + Ts
                gm.terminal, gm.direction = True, -1.0
                evs.append((gp, "release+", i))
                evs.append((gm, "release-", i))
            else:
                s = modes[i]

                def gz(t, y, widx=widx, s=s):
                    return s * y[widx]
                gz.terminal, gz.direction = True, -1.0
                evs.append((gz, "zero", i))
        # Non-terminal guard events (grazing protection).  A zero-speed crossing
        # or a threshold crossing that goes out and back within ONE integrator
        # step is invisible to sign-change event detection.  We therefore also
        # locate (i) speed extrema of each slipping inertia (acceleration = 0)
        # and (ii) extrema of T_e of each stuck inertia (dT_e/dt = 0) while the
        # other inertia moves; run() checks them after every segment and
        # restarts at the missed crossing if an extremum lies beyond it.
        for i in (0, 1):
            if modes[i] != 0:
                def ga(t, y, i=i, m=tuple(modes)):
                    return self.accel(y, m)[i]
                ga.terminal, ga.direction = False, 0.0
                evs.append((ga, "ext", i))
            elif modes[1 - i] != 0:
                def gd(t, y, i=i, m=tuple(modes)):
                    return self.dTe_stuck(y, m, i)
                gd.terminal, gd.direction = False, 0.0
                evs.append((gd, "teext", i))
        return evs

    # ---------------------------------------------------------------- driver
    def decide(self, t, y, modes, fired):
        """Resolve mode changes at an event instant. fired = (kind, inertia) or None.
        Returns new modes, new y, list of switch records."""
        modes = list(modes)
        y = np.array(y, dtype=float)
        switches = []
        for it in range(10):
            changed = False
            Te = self.Te(y)
            for i in (0, 1):
                widx = 1 if i == 0 else 3
                if modes[i] == 0:
                    is_fired = fired is not None and fired[1] == i and fired[0].startswith("release")
                    if abs(Te[i]) > self.Ts[i] or is_fired:
                        s = 1 if Te[i] > 0 else -1
                        if is_fired:
                            s = 1 if fired[0] == "release+" else -1
                        modes[i] = s
                        y[widx] = s * self.nudge
                        switches.append((t, i, 0, s))
                        changed = True
                        fired = None if (fired and fired[1] == i) else fired
                elif fired is not None and fired[0] == "zero" and fired[1] == i:
                    s_old = modes[i]
                    y[widx] = 0.0
                    Te = self.Te(y)
                    if abs(Te[i]) <= self.Ts[i]:
                        modes[i] = 0
                        switches.append((t, i, s_old, 0))
                    else:
                        s = 1 if Te[i] > 0 else -1
                        if s == s_old:
                            # spurious zero crossing right after a release: keep slipping
                            y[widx] = s * self.nudge
                            switches.append((t, i, s_old, s))  # recorded, flagged below
                        else:
                            modes[i] = s
                            y[widx] = s * self.nudge
                            switches.append((t, i, s_old, s))
                    fired = None
                    changed = True
            if not changed:
                break
        return modes, y, switches

    def run(self, T, y0=None, modes0=(0, 0), t0=0.0, record_dense=True):
        p = self.p
        n = 6 if self.energy else 4
        y = np.zeros(n) if y0 is None else np.array(y0, dtype=float)
        if y0 is not None and len(y) < n:
            y = np.concatenate([y, np.zeros(n - len(y))])
        t = t0
        modes = list(modes0)
        self.nfev = 0
        self.missed = 0
        # initial consistency: stuck inertias with |Te| > Ts release at once
        modes, y4, sw = self.decide(t, y[:4], modes, None)
        y[:4] = y4
        switches = [s for s in sw]
        segments = []
        extrema = []
        spurious = 0
        nseg = 0
        while t < T:
            nseg += 1
            if nseg > 10_000_000:
                raise RuntimeError("too many segments")
            if p.single_bit:
                rhs = self.single_rhs_factory(modes)
            else:
                rhs = self.rhs_factory(modes)
            evs = self.make_events(modes)
            sol = solve_ivp(rhs, (t, T), y, method=self.method, rtol=self.rtol,
                            atol=self.atol, max_step=self.max_step,
                            events=[e[0] for e in evs], dense_output=record_dense)
            if sol.status < 0:
                raise RuntimeError(sol.message)
            t_end = sol.t[-1]
            seg = dict(t0=t, t1=t_end, modes=tuple(modes), sol=sol.sol,
                       y0=y.copy(), y1=sol.y[:, -1].copy(), fired=None)
            fired, tf, yf = None, None, None
            if sol.status == 1:
                for j, e in enumerate(evs):
                    if e[0].terminal and len(sol.t_events[j]) > 0:
                        te = sol.t_events[j][-1]
                        if tf is None or te < tf:
                            tf, fired, yf = te, (e[1], e[2]), sol.y_events[j][-1]
            # grazing check: missed zero-speed / threshold crossings
            miss = self.check_missed(t, seg, evs, sol, tf if tf is not None else t_end)
            if miss is not None:
                tf, fired = miss
                yf = sol.sol(tf)
                self.missed += 1
            for j, e in enumerate(evs):
                if e[1] == "ext" and e[2] == 1:
                    for te, ye in zip(sol.t_events[j], sol.y_events[j]):
                        if tf is None or te <= tf:
                            extrema.append((te, ye[3]))
            segments.append(seg)
            if tf is None:
                t = t_end
                y = sol.y[:, -1]
                break
            t = tf
            y = np.array(yf, dtype=float)
            seg["t1"] = tf
            seg["y1"] = y.copy()
            seg["fired"] = fired
            modes_new, y4, sw = self.decide(t, y[:4], modes, fired)
            for s in sw:
                if s[2] == s[3]:
                    spurious += 1
                else:
                    switches.append(s)
            y[:4] = y4
            modes = modes_new
        self.result = Result(self, segments, switches, extrema, y, modes, spurious, T)
        self.result.missed = self.missed
        return self.result

    def check_missed(self, t0, seg, evs, sol, t_stop):
        """Return (t, fired) of the earliest crossing missed inside one step, or None."""
        from scipy.optimize import brentq
        best = None
        for j, e in enumerate(evs):
            if e[1] not in ("ext", "teext"):
                continue
            i = e[2]
            widx = 1 if i == 0 else 3
            tl = t0
            for te, ye in zip(sol.t_events[j], sol.y_events[j]):
                if te > t_stop:
                    break
                if e[1] == "ext":
                    s = seg["modes"][i]
                    g = lambda tt: s * sol.sol(tt)[widx]
                    if g(te) < 0.0 and g(tl) > 0.0:
                        tr = brentq(g, tl, te, xtol=1e-15, rtol=4 * np.finfo(float).eps)
                        cand = (tr, ("zero", i))
                    else:
                        cand = None
                else:
                    Te = self.Te(ye)[i]
                    if abs(Te) > self.Ts[i]:
                        sg = 1.0 if Te > 0 else -1.0
                        g = lambda tt: sg * self.Te(sol.sol(tt))[i] - self.Ts[i]
                        if g(tl) < 0.0:
                            tr = brentq(g, tl, te, xtol=1e-15, rtol=4 * np.finfo(float).eps)
                            cand = (tr, ("release+" if sg > 0 else "release-", i))
                        else:
                            cand = None
                    else:
                        cand = None
                if cand is not None and (best is None or cand[0] < best[0]):
                    best = cand
                tl = te
        return best

    # single inertia (bit only, no spring) for the analytic test
    def single_rhs_factory(self, modes):
        p = self.p
        mb = modes[1]

        def rhs(t, y):
            self.nfev += 1
            wb = y[3]
            if mb == 0:
                return np.array([0.0, 0.0, 0.0, 0.0] + ([0.0, 0.0] if self.energy else []))
            Tfb = self.fric(1, wb, mb)
            out = [0.0, 0.0, wb, -Tfb / p.Jb]
            if self.energy:
                out += [0.0, Tfb * wb]
            return np.array(out)
        return rhs


class Result:
    def __init__(self, sim, segments, switches, extrema, y_end, modes_end, spurious, T):
        self.sim, self.segments, self.switches = sim, segments, switches
        self.extrema, self.y_end, self.modes_end, self.spurious, self.T = extrema, y_end, modes_end, spurious, T

    def state(self, t):
        """State at time t (uses the last segment containing t)."""
        for s in self.segments:
            if s["t0"] <= t <= s["t1"]:
                if s["t1"] == s["t0"]:
                    return s["y1"]
                return s["sol"](t)
        raise ValueError(t)

    def bit_metrics(self, ta=100.0, tb=200.0):
        segs = [s for s in self.segments if s["t1"] > ta and s["t0"] < tb]
        stuck_time = 0.0
        cand = [self.state(ta)[3], self.state(tb)[3]]
        for s in segs:
            a, b = max(s["t0"], ta), min(s["t1"], tb)
            if s["modes"][1] == 0:
                stuck_time += b - a
                cand.append(0.0)
            else:
                cand.append(s["y0"][3] if s["t0"] >= ta else cand[0])
                if s["t1"] <= tb:
                    # a bit zero-speed event ends the segment at w_b = 0 exactly
                    cand.append(0.0 if s["fired"] == ("zero", 1) else s["y1"][3])
                else:
                    cand.append(cand[1])
        for te, w in self.extrema:
            if ta <= te <= tb:
                cand.append(w)
        sw_in = [s for s in self.switches if ta <= s[0] <= tb]
        onsets = [s[0] for s in self.switches if s[1] == 1 and s[3] == 0 and ta <= s[0] <= tb]
        period = float(np.mean(np.diff(onsets))) if len(onsets) >= 2 else float("nan")
        bit_break = [s[0] for s in self.switches if s[1] == 1 and s[2] == 0 and s[3] != 0]
        bit_stick = [s[0] for s in self.switches if s[1] == 1 and s[2] != 0 and s[3] == 0]
        mean = (self.state(tb)[2] - self.state(ta)[2]) / (tb - ta)
        return dict(
            max_wb=float(max(cand)), min_wb=float(min(cand)), mean_wb=float(mean),
            stick_frac=stuck_time / (tb - ta), period=period, n_stick_onsets=len(onsets),
            n_switches=len(sw_in), n_switches_total=len(self.switches),
            first_bit_breakaway=bit_break[0] if bit_break else float("nan"),
            first_bit_stick=bit_stick[0] if bit_stick else float("nan"),
            mean_wr=float((self.state(tb)[0] - self.state(ta)[0]) / (tb - ta)),
            bit_backward=bool(min(cand) < -1e-9),
            final_modes=tuple(self.modes_end), last_switch=self.switches[-1][0] if self.switches else float("nan"),
        )

    def classify(self, ta=100.0, tb=200.0):
        m = self.bit_metrics(ta, tb)
        if m["stick_frac"] > 0 and m["mean_wb"] > 1e-6:
            return "stick-slip", m
        if tuple(self.modes_end) == (0, 0) and m["mean_wb"] <= 1e-6:
            return "stop", m
        if m["stick_frac"] == 0:
            return "slip", m
        return "other", m

    def energy_check(self):
        sim = self.sim
        p = sim.p
        y = self.y_end
        W = sim.Tm * y[0]
        KE = 0.5 * p.Jr * y[1] ** 2 + 0.5 * p.Jb * y[3] ** 2
        PE = 0.5 * p.k * (y[0] - y[2]) ** 2
        Dv, Df = y[4], y[5]
        return dict(W_in=W, KE=KE, PE=PE, D_visc=Dv, D_fric=Df,
                    residual=W - KE - PE - Dv - Df, rel=(W - KE - PE - Dv - Df) / max(abs(W), 1e-300))


# -------------------------------------------------------------------- cases
def case_params(name, **kw):
    if name == "fig3":
        p = Params(law_r="coulomb", law_b="coulomb", cb=0.03, Wob=100.0, u=7.4, Tsr=0.3, Tcr=0.05)
    elif name.startswith("fig4"):
        p = Params(law_r="exp", law_b="exp", gr=0.9, gb=0.9, u=10.0, cb=0.03, Wob=100.0, Tsr=4.0, Tcr=2.0)
        sub = name.split("-")[1] if "-" in name else "1"
        if sub == "2":
            p = replace(p, Tsr=0.3, Tcr=0.05)
        elif sub == "3":
            p = replace(p, Wob=11.0)
    else:
        raise ValueError(name)
    return replace(p, **{k: v for k, v in kw.items() if v is not None})


def simulate(p, T=200.0, rtol=1e-10, atol=1e-12, max_step=0.05, energy=False):
    sim = Sim(p, rtol=rtol, atol=atol, max_step=max_step, energy=energy)
    return sim.run(T)


def selftest():
    ok = True
    # 1. analytic single inertia: J=0.0318, Tc=5, Ts=8, w0=3 -> stop at J*w0/Tc
    p = Params(single_bit=True, law_b="coulomb", Wob=100.0, k=0.0, c=0.0, cb=0.0, u=0.0)
    sim = Sim(p, energy=True)
    r = sim.run(1.0, y0=[0, 0, 0, 3.0], modes0=(0, 1))
    tstop = p.Jb * 3.0 / p.Tcb
    sw = r.switches
    t_stick = [s[0] for s in sw if s[1] == 1 and s[3] == 0]
    err = abs(t_stick[0] - tstop)
    phi_exp = 0.5 * 3.0 * tstop
    e = r.energy_check()
    print(f"[analytic] t_stop={t_stick[0]:.15f} exact={tstop:.15f} err={err:.2e}; "
          f"phi_b_final={r.y_end[2]:.15f} exact={phi_exp:.15f}; switches={len(sw)}; final mode={r.modes_end[1]}; "
          f"friction dissipation={e['D_fric']:.12f} vs KE0={0.5*p.Jb*9:.12f}")
    ok &= err < 1e-12 and len(sw) == 1 and r.modes_end[1] == 0
    # 2. energy balance for fig3 and fig4-1
    for name in ("fig3", "fig4-1"):
        p = case_params(name)
        r = simulate(p, T=200.0, energy=True)
        e = r.energy_check()
        print(f"[energy {name}] W_in={e['W_in']:.6f} KE={e['KE']:.6f} PE={e['PE']:.6f} "
              f"Dv={e['D_visc']:.6f} Df={e['D_fric']:.6f} residual={e['residual']:.3e} rel={e['rel']:.3e} "
              f"switches={len(r.switches)} spurious={r.spurious}")
        ok &= abs(e["rel"]) < 1e-8
    print("SELFTEST", "PASS" if ok else "FAIL")
    return ok


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--case", default="fig3", help="fig3 | fig4-1 | fig4-2 | fig4-3")
    for k in ("u", "tsr", "tcr", "cb", "wob", "gr", "gb"):
        r.add_argument("--" + k, type=float)
    r.add_argument("--T", type=float, default=200.0)
    r.add_argument("--window", type=float, nargs=2, default=(100.0, 200.0))
    r.add_argument("--rtol", type=float, default=1e-10)
    r.add_argument("--atol", type=float, default=1e-12)
    r.add_argument("--max-step", type=float, default=0.05)
    r.add_argument("--energy", action="store_true")
    r.add_argument("--switches", action="store_true", help="print the switch log")
    sub.add_parser("selftest")
    a = ap.parse_args(argv)
    if a.cmd == "selftest":
        sys.exit(0 if selftest() else 1)
    p = case_params(a.case, u=a.u, Tsr=a.tsr, Tcr=a.tcr, cb=a.cb, Wob=a.wob, gr=a.gr, gb=a.gb)
    t0 = time.time()
    sim = Sim(p, rtol=a.rtol, atol=a.atol, max_step=a.max_step, energy=a.energy)
    res = sim.run(a.T)
    el = time.time() - t0
    cls, m = res.classify(*a.window)
    out = dict(params={**asdict(p), "Tsb": p.Tsb, "Tcb": p.Tcb}, classification=cls, metrics=m,
               nfev=sim.nfev, wall_s=el, segments=len(res.segments), spurious=res.spurious)
    if a.energy:
        out["energy"] = res.energy_check()
    print(json.dumps(out, indent=1, default=str))
    if a.switches:
        names = {0: "r", 1: "b"}
        for s in res.switches:
            print(f"{s[0]:.12f} {names[s[1]]} {s[2]:+d} -> {s[3]:+d}")


if __name__ == "__main__":
    main()
