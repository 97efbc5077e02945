#!/usr/bin/env python3
"""Writes the Well A scenarios (Aarsnes & Shor 2018, synthetic well) and the deviated
versions of string scenarios: python3 tools/well/make_scenarios.py (from the repo root)."""
import math

SECTIONS = [("drill pipe", None, 0.146529, 0.123024, 61e9),
            ("BHA 1", 19.08, .150167, .096799, 67e9),
            ("BHA 2 (collar)", 10.24, .206375, .076200, 67e9),
            ("BHA 3", 57.24, .150167, .096799, 67e9),
            ("BHA 4 (collar)", 9.75, .206248, .069850, 67e9),
            ("BHA 5", 95.40, .150167, .096799, 67e9),
            ("BHA 6 (collar)", 38.75, .222392, .095964, 67e9)]
PI_FIELD = ('kind = "pid"\nkp = 38000.0\nki = 100000.0\nkd = 0.0\nanti_windup = false\n'
            'feed_forward = false\nsetpoint_filter = 1.0')
COULOMB_BIT = 'law = "coulomb"\nmu_s = 0.5\nmu_c = 0.4\nR_b = 0.108'
FIELD_BIT = 'law = "exponential"\ngamma = 0.9\nmu_s = 0.8\nmu_c = 0.5\nR_b = 0.108'
# Viscous damping per metre of the open code (Aarsnes & Shor 2018) as it acts: its
# torsionalWaveStep.m applies S = dt*kt*(alpha + beta) = 2 dt kt w and subtracts dt*S, so
# dw/dt = -2 kt dt w, i.e. c = 2 kt dt rho J_p N m s/rad per m; parameters_Synthetic_Case.m:
# kt = 100, 1,000 cells over 3,100 m, dt = 0.99 dx/c_t = 1.10e-3 s, rho J_p = 0.179 kg m:
# c = 0.0394 (src/report/aarsnes_shor.rs OPEN_CODE_DAMPING).
OPEN_CODE_DAMPING = 0.0394
DAMPING_NOTE = ("Damping {d} N m s/rad per m: the viscous damping of the Aarsnes-Shor open code as it acts at its "
                "1,000-cell step on Well A (torsionalWaveStep.m multiplies its kt = 100 by the step twice: "
                "c = 2 kt dt rho J_p = 2 x 100 x 1.10e-3 s x 0.179 kg m = 0.0394; it shrinks with the step; "
                "src/report/aarsnes_shor.rs). ")


def well_a(name, rpm, desc, wob=0.0, dur=60.0, window=None, bit=COULOMB_BIT, elements=1000, threshold=1.0,
           damping=0.0):
    md = 3100.0
    bha = sum(s[1] for s in SECTIONS[1:])
    secs = ""
    for (n, l, od, idd, g) in SECTIONS:
        l = md - bha if l is None else l
        secs += (f'\n[[string.sections]]\nname = "{n}"\nlength = {l:.2f}\nouter_diameter = {od}\n'
                 f'inner_diameter = {idd}\nshear_modulus = {g:.4g}\ndensity = 7850.0\n')
    w = rpm * 2 * math.pi / 60
    window = window or [dur / 2, dur]
    return f'''name = "{name}"
description = """{desc}"""

[sim]
duration = {dur}
sample_time = 0.01
window = [{window[0]}, {window[1]}]

[plant]
model = "string"
J_r = 2900.0
J_b = 0.5
c_r = 0.0
c_b = 0.0
k_m = 1.0

[string]
elements = {elements}
damping = {damping}
{secs}
[well]
survey = [[0.0, 0.0], [1500.0, 0.0], [2100.0, 60.0], [4000.0, 60.0]]
mud_density = 0.0
friction_static = 0.3
friction_ratio = 0.65
velocity_threshold = {threshold}

[friction.rotary]
law = "coulomb"
T_s = 0.0
T_c = 0.0

[friction.bit]
{bit}

[operation]
wob = {wob}
speed_ref = {w:.6f}

[controller]
{PI_FIELD}
'''


COMMON = ("Well A of Aarsnes & Shor (2018), their synthetic well (Fig. 4; open code parameters_Synthetic_Case.m): "
          "vertical to 1,500 m MD, build at 3 deg/30 m to 60 deg at 2,100 m, a 1,000 m 60 deg lateral: bit at 3,100 m MD "
          "(REFERENCES 'Real wells'). Sections top to bit: 2,869.54 m of drill pipe (OD 0.146529, ID 0.123024 m, G 61 GPa) "
          "over the 230.46 m BHA of six sections (lengths, OD, ID of the open code, G 67 GPa), rho 7850 kg/m3, in 1000 "
          "elements shared by length. Top drive J_TD = 2900 kg m2 (J_r), c_r = 0; bit J_b = 0.5 kg m2 (ASSUMED: a bit's "
          "own inertia; the BHA inertia, ~74 kg m2, is in its sections), c_b = 0. Wellbore friction mu = 0.3, "
          "f_rat = 0.65 (the open code's MAIN.m values), pipe in air (mud_density 0, as the paper), side torque per "
          "metre mu g rho A sin(inc) r_o (the open code omits g; we keep it), velocity_threshold 1.0 rad/s (the open "
          "code's synthetic-well band). ")
START_DAMPING = ("Damping 0 (the paper's analytic (38)-(40) neglect viscous losses; the open code's kt acts as 0.0394 "
                 "N m s/rad per m at its 1,000-cell step and shrinks with the step; reports/aarsnes-shor-2018.md shows "
                 "a run with it). ")

if __name__ == "__main__":
    for rpm in (40, 60, 80):
        desc = COMMON + START_DAMPING + (f"Off-bottom start-up (wob = 0: no bit torque) from rest to {rpm} rpm under the field top "
                         "drive of the open code (PI on top-drive speed, Kp 38e3 N m s/rad, Ki 100e3 N m/rad, set-point "
                         "through a 1 s first-order filter: controllers/td-pi-field.toml, also the [controller] here), "
                         "60 s, sampled at 0.01 s as the open code. Distributed stiction alone drives stick-slip here "
                         "(the paper's claim).")
        open(f"scenarios/well-a-startup-{rpm}rpm.toml", "w").write(well_a(f"well-a-startup-{rpm}rpm", rpm, desc))
    desc = COMMON + DAMPING_NOTE.format(d=OPEN_CODE_DAMPING) + ("On bottom: the same well drilling at 60 rpm with wob = 50 kN and the field bit friction of this "
                     "workbench's field set (exponential law (9), gamma 0.9 s/rad, mu_s 0.8, mu_c 0.5, R_b 0.108 m "
                     "ASSUMED, as field-low-speed1), from rest under the field top drive, 120 s, window [60, 120] s.")
    open("scenarios/well-a-on-bottom.toml", "w").write(
        well_a("well-a-on-bottom", 60, desc, wob=50000.0, dur=120.0, window=[60.0, 120.0], bit=FIELD_BIT,
              damping=OPEN_CODE_DAMPING))


DEVIATED_SURVEY = "[[0.0, 0.0], [500.0, 0.0], [1400.0, 45.0], [4500.0, 45.0]]"
DEVIATED_WELL = f'''[well]
survey = {DEVIATED_SURVEY}
mud_density = 1200.0
friction_static = 0.25
friction_ratio = 0.7
velocity_threshold = 0.0
'''
DEVIATED_NOTE = ("Deviated well path (ASSUMED, a typical J-profile): vertical to 500 m MD, build at 1.5 deg/30 m to 45 deg "
                 "at 1,400 m, 45 deg tangent beyond; wellbore friction mu = 0.25 (ASSUMED, within the 0.2-0.35 of "
                 "water/oil-based mud in open hole), f_rat = 0.7 (ASSUMED), mud 1,200 kg/m3 (buoyancy), exact stick/slip "
                 "(velocity_threshold 0); side torque per metre mu g (rho - rho_mud) A sin(inc) r_o at every node. ")


def deviated(src, name, extra_desc, elements=None):
    text = open(f"scenarios/{src}.toml").read()
    text = text.replace(f'name = "{src}"', f'name = "{name}"', 1)
    i = text.index('description = """') + len('description = """')
    text = text[:i] + f"Deviated version of {src}: " + DEVIATED_NOTE + extra_desc + " Original: " + text[i:]
    if elements:
        import re
        text = re.sub(r"(?m)^elements = \d+", f"elements = {elements}", text)
    j = text.index("[friction.rotary]")
    return text[:j] + DEVIATED_WELL + "\n" + text[j:]


if __name__ == "__main__":
    # Side friction of 3,000 m of 5 in. pipe on this path: F_c = 3.524 N m/m times
    # ∫ sin(inc) = 335.6 + 1131.4 m: tau_m = 5,170 N m (38), slipping f_rat tau_m = 3,619 N m.
    for src, u0 in (("string-field-3000m", 3680.3), ("string-startup-ramp", 3299.1)):
        u = u0 + 3619.0
        text = deviated(src, f"{src}-deviated", "Everything else as the vertical original (same pipe, ends, friction "
                        "laws at the ends, operation), so that the vertical/deviated pair differ only by the well "
                        f"path, its side friction and the open-loop torque: u = {u0} + 3619 = {u:.1f} N m, the "
                        "original's plus the slipping side friction f_rat tau_m (tau_m = int F_c dx = 5,170 N m, (38); "
                        "the vertical u would leave the whole string stuck).")
        text = text.replace(f"u = {u0}", f"u = {u:.1f}")
        open(f"scenarios/{src}-deviated.toml", "w").write(text)
    # A deviated 4,500 m well drilling.
    base = open("scenarios/string-field-3000m.toml").read()
    text = deviated("string-field-3000m", "well-deviated-4500m-drilling",
                    "4,500 m of 5 in. drill pipe (as string-field-3000m but 4,500 m, 150 elements) drilling at 50 kN "
                    "WOB with the field bit friction of the field set (exponential law, gamma 0.9, mu_s 0.8, mu_c 0.5, "
                    "R_b 0.108 m ASSUMED) under the field top drive PI of the Aarsnes-Shor open code "
                    "(controllers/td-pi-field.toml) at 60 rpm, from rest; 120 s, window [60, 120] s. "
                    + DAMPING_NOTE.format(d=OPEN_CODE_DAMPING) + "The same value per metre is used for this 5 in. "
                    "pipe (ASSUMED: the open code's kt was set for Well A's pipe).", elements=150)
    text = text.replace("damping = 0.0\n", f"damping = {OPEN_CODE_DAMPING}\n", 1)
    text = text.replace("length = 3000.0", "length = 4500.0")
    text = text.replace("speed_ref = 1.0", "speed_ref = 6.283185")
    text = text.replace('[controller]\nkind = "open-loop"\nu = 3680.3', '[controller]\n' + PI_FIELD)
    text = text.replace("duration = 300.0", "duration = 120.0").replace("window = [100.0, 300.0]", "window = [60.0, 120.0]")
    open("scenarios/well-deviated-4500m-drilling.toml", "w").write(text)
