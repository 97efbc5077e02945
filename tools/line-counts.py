#!/usr/bin/env python3
"""Per-module line counts of the Rust sources at two or more commits, and the feature
ledger of issue 17's "src/ smaller at equal features".

    python3 tools/line-counts.py                  # 2ac6441 (issue 17's measured main) vs HEAD
    python3 tools/line-counts.py 2ac6441 main HEAD

A module is a directory under src/ (src/spec/ counted as its new name src/input/) or a
top-level file of src/; the Python bridge (python/src/) and the FMU crate (fmu/src/) are
rows of their own. Lines are newline counts of the .rs files (comments and docs included:
the crate documents itself in its doc comments).

The ledger: the non-merge commits since BASE that touched the sources, each attributed to
the issue it built (FEATURES below: 18 the real well, 19 the string top-drive laws, 20 the
FMU, 21 the new user's hour) or to issue 17 itself (REFACTOR). A feature commit's net
lines (added - removed, per file, `git show --numstat`) are the lines that feature
brought; "equal features" is then NOW - ledger, per module. A commit in neither list
(e.g. one made after this table was written) counts as no feature and is printed as
unclassified, so that the attribution is checked, not assumed; merge commits (conflict
resolutions) are not attributed and show up as the residue.
"""
import subprocess
import sys
from collections import defaultdict

BASE = "2ac6441"
ROOTS = ("src/", "python/src/", "fmu/src/")

# Commit -> issue, for the commits that built a feature of another issue.
FEATURES = {
    18: """9ec4735 ba1b400 0ea181a 94f6ff2 bbd52a4 8c844c3 1c50f2c 17282dd eb2fae0 3dae530
           aafbce6 f245759 6d6e821 5616171 bbfad55 04d2aa3 26b96ca ca58412""",
    19: """a59c9c6 5c348db 58b1b5b 4718b84 fa523cc 8ea26fa b4cad4b 83ae760 9a5c9e3 f9012f1
           ba1e025 cfbdae3
           15747cc 4c864e1 2eaf77b 95c3a17 d29a970 6bb7120 352125e 41c26c8 b2a4e09 03ba99a
           0ba1ace""",
    20: "d517761 328b2b0 d749f87 24afd42 8f85d80 f609517",
    21: "a49a336 b949d79 da43cc7 bef5177 07ffde1 231103f 46e0c1b c9f58d5 1c59d1a ef34929",
}
# Issue 17's own commits (consolidation, the steppable loop, timing, the input rename).
REFACTOR = """316a6c5 b7c1cc1 121cb02 5bcaee2 49f4854 7105aa6 1673fe0 ec8f98f bd05737 72955cc
              c180f29 ed5ca4e 4864714 1007faa ba3c3f2 d0b6159 b1ed722 5aba323 85d18a2 b2caa89
              768e53a 56e0555 95f89ab 00ecca5 19047b8 8752dff"""


def git(*args):
    return subprocess.run(["git", *args], check=True, capture_output=True, text=True).stdout


def module(path):
    """The row a file is counted in."""
    if path.startswith("python/src/"):
        return "python/src"
    if path.startswith("fmu/src/"):
        return "fmu/src"
    rest = path[len("src/"):]
    if "/" in rest:
        top = rest.split("/")[0]
        return "src/" + ("input" if top == "spec" else top) + "/"
    return path


def counts(commit):
    files = [f for f in git("ls-tree", "-r", "--name-only", commit).splitlines()
             if f.endswith(".rs") and f.startswith(ROOTS)]
    out = defaultdict(int)
    for f in files:
        out[module(f)] += git("show", f"{commit}:{f}").count("\n")
    return out


def short(h):
    return git("rev-parse", "--short=7", h).strip()


def ledger(base, head):
    """(per issue per module net lines, unclassified commits)."""
    owner = {}
    for issue, hashes in FEATURES.items():
        for h in hashes.split():
            owner[short(h)] = issue
    for h in REFACTOR.split():
        owner[short(h)] = 17
    per = defaultdict(lambda: defaultdict(int))
    unclassified = []
    log = git("log", "--no-merges", "--format=%h", f"{base}..{head}", "--", *ROOTS).split()
    for h in log:
        h = short(h)
        issue = owner.get(h)
        if issue is None:
            unclassified.append(h)
            issue = 17
        for line in git("show", "--numstat", "--format=", h, "--", *ROOTS).splitlines():
            a, d, path = line.split("\t")
            if a == "-":
                continue
            if "=>" in path:  # a rename: count under the new name
                path = path.replace("{", "").replace("}", "").split(" => ")[-1]
                path = path if path.startswith(ROOTS) else path
            per[issue][module(path)] += int(a) - int(d)
    return per, unclassified


def main():
    commits = sys.argv[1:] or [BASE, "HEAD"]
    table = [counts(c) for c in commits]
    per, unclassified = ledger(commits[0], commits[-1])
    feat = defaultdict(int)
    for issue in FEATURES:
        for m, n in per[issue].items():
            feat[m] += n
    rows = sorted(set().union(*table))
    heads = [f"{c[:10]:>10}" for c in commits]
    print(f"{'module':<22}" + "".join(heads) + f"{'features':>10}{'equal-feat':>11}{'vs base':>9}")
    tot = [0] * len(commits)
    tf = 0
    for m in rows:
        vals = [t.get(m, 0) for t in table]
        tot = [a + b for a, b in zip(tot, vals)]
        tf += feat[m]
        eq = vals[-1] - feat[m]
        print(f"{m:<22}" + "".join(f"{v:>10}" for v in vals) + f"{feat[m]:>10}{eq:>11}{eq - vals[0]:>+9}")
    eq = tot[-1] - tf
    print(f"{'total':<22}" + "".join(f"{v:>10}" for v in tot) + f"{tf:>10}{eq:>11}{eq - tot[0]:>+9}")
    src = [sum(v for m, v in t.items() if m.startswith("src")) for t in table]
    fsrc = sum(v for m, v in feat.items() if m.startswith("src"))
    print(f"{'src/ only':<22}" + "".join(f"{v:>10}" for v in src) + f"{fsrc:>10}{src[-1] - fsrc:>11}"
          f"{src[-1] - fsrc - src[0]:>+9}")
    print("\nfeature ledger (net lines of the issue's commits, per module):")
    for issue in FEATURES:
        mods = {m: n for m, n in per[issue].items() if n}
        print(f"  issue {issue}: {sum(mods.values()):>6}  " +
              ", ".join(f"{m} {n:+}" for m, n in sorted(mods.items(), key=lambda x: -abs(x[1]))))
    print(f"  issue 17 and unclassified (not a feature): {sum(per[17].values()):+}")
    attributed = sum(sum(d.values()) for d in per.values())
    print(f"  merge residue (conflict resolutions, unattributed): {tot[-1] - tot[0] - attributed:+}")
    if unclassified:
        print(f"  unclassified commits (counted as no feature): {' '.join(unclassified)}")


if __name__ == "__main__":
    main()
