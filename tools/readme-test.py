#!/usr/bin/env python3
"""Runs every runnable command of README.md on a fresh checkout (issue 21, items 1 and 2).

    python3 tools/readme-test.py [--timeout SECONDS] [--keep]

What it does, from the repository root:
1. Checks the README's fences: a fenced block is ```sh (shell, run), ```python (run),
   or one of ```text / ```toml / ```rust (illustration, not run). Any other fence (a bare
   ```, ```bash, ```console, ...) is an error, so no shell block escapes the test.
2. Makes a fresh-clone layout: `git worktree add --detach` of HEAD (plus uncommitted
   changes of tracked files, through `git stash create`) in a temporary directory. Its
   `target/` is a symbolic link to this checkout's `target/`, so the dependencies are not
   rebuilt (the workspace crates are: cargo sees the new files; an untracked source file
   of this checkout is not in the copy, so commit or `git add` new files first).
3. Runs every line of every ```sh block from the checkout's root with `bash -c`, in
   order, each with a time limit (default 600 s, `--timeout` or README_TEST_TIMEOUT),
   `target/py-venv/bin` first on PATH (the environment `python/run-tests.sh` creates, where
   the Python package is installed: `python` and `pip` there), and every ```python block
   with that environment's Python. A line ending in `\\` continues on the next line;
   comment lines are skipped. A non-zero exit or a timeout fails the test.
4. Checks `git status --porcelain` of the checkout afterwards: empty (the README's
   commands write only git-ignored files; `bench` leaves the committed reports alone when
   nothing but timing changed).

Lines that are not run, each with its reason, are in SKIP below; a SKIP entry that no
longer appears in the README is an error. Exit 0 when everything holds.
"""

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

# Commands shown in ```sh blocks that this test does not run, and why.
SKIP = {
    "bash test.sh": "the whole test suite: .ci/run runs it as its own step, before this test",
    "pip install ./python": "python/run-tests.sh (run by test.sh, before this test) does exactly this install into target/py-venv",
    'pip install "./python[gym]"': "the same install with the gym extra (python/run-tests.sh installs gymnasium)",
}
RUN = {"sh", "python"}
ILLUSTRATION = {"text", "toml", "rust"}


def blocks(readme):
    """(language, first line number, lines) of every fenced block; errors on unknown fences."""
    out, cur, errors = [], None, []
    for n, line in enumerate(open(readme, encoding="utf-8"), 1):
        m = re.match(r"^\s*```(.*)$", line.rstrip("\n"))
        if not m:
            if cur:
                cur[2].append(line.rstrip("\n"))
            continue
        lang = m.group(1).strip()
        if cur is None:
            if lang not in RUN | ILLUSTRATION:
                errors.append(f"README.md:{n}: fence ```{lang}: use ```sh (run by this test), ```python, or ```text for an illustration")
            cur = (lang, n + 1, [])
        else:
            if lang:
                errors.append(f"README.md:{n}: a closing fence carries a language ({lang!r})")
            out.append(cur)
            cur = None
    if cur:
        errors.append(f"README.md:{cur[1] - 1}: fence never closed")
    return out, errors


def commands(lines):
    """Shell commands of a block: comment and empty lines dropped, `\\` continuations joined."""
    cmds, acc = [], ""
    for line in lines:
        s = line.strip()
        if not acc and (not s or s.startswith("#")):
            continue
        if s.endswith("\\"):
            acc += s[:-1] + " "
            continue
        cmds.append((acc + s).strip())
        acc = ""
    if acc:
        cmds.append(acc.strip())
    return cmds


def skip_reason(cmd):
    # A trailing comment does not change the command.
    core = re.sub(r"\s+#.*$", "", cmd).strip()
    return SKIP.get(core)


def sh(args, cwd, check=True):
    return subprocess.run(args, cwd=cwd, check=check, text=True, capture_output=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timeout", type=float, default=float(os.environ.get("README_TEST_TIMEOUT", 600)))
    ap.add_argument("--keep", action="store_true", help="keep the temporary checkout")
    args = ap.parse_args()
    repo = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
    readme = os.path.join(repo, "README.md")
    found, errors = blocks(readme)
    text = open(readme, encoding="utf-8").read()
    for cmd in SKIP:
        if cmd not in text:
            errors.append(f"tools/readme-test.py: SKIP entry {cmd!r} is not in README.md any more: remove it")
    if errors:
        print("\n".join(errors))
        return 1
    venv_bin = os.path.join(repo, "target", "py-venv", "bin")
    if not os.path.exists(os.path.join(venv_bin, "python")):
        print(f"readme-test: {venv_bin}/python missing: run `bash python/run-tests.sh` first (it creates the environment)")
        return 1

    tmp = tempfile.mkdtemp(prefix="stickslip-readme-")
    clone = os.path.join(tmp, "stickslip")
    rev = sh(["git", "stash", "create"], repo).stdout.strip() or sh(["git", "rev-parse", "HEAD"], repo).stdout.strip()
    sh(["git", "worktree", "add", "--detach", "--quiet", clone, rev], repo)
    os.symlink(os.path.join(repo, "target"), os.path.join(clone, "target"))
    env = dict(os.environ, PATH=venv_bin + os.pathsep + os.environ.get("PATH", ""), VIRTUAL_ENV=os.path.dirname(venv_bin))
    env.pop("PYTHONPATH", None)
    failures, ran, skipped = [], 0, 0
    try:
        for lang, line, body in found:
            if lang == "sh":
                todo = [(c, ["bash", "-euo", "pipefail", "-c", c]) for c in commands(body)]
            elif lang == "python":
                path = os.path.join(tmp, f"readme-block-{line}.py")
                with open(path, "w", encoding="utf-8") as f:
                    f.write("\n".join(body) + "\n")
                todo = [(f"```python block at README.md:{line}", [os.path.join(venv_bin, "python"), path])]
            else:
                continue
            for cmd, argv in todo:
                why = skip_reason(cmd) if lang == "sh" else None
                if why:
                    print(f"readme-test: SKIP  README.md:{line}: {cmd}  ({why})")
                    skipped += 1
                    continue
                t0 = time.monotonic()
                try:
                    p = subprocess.run(argv, cwd=clone, env=env, text=True, capture_output=True, timeout=args.timeout)
                    ok, tail = p.returncode == 0, (p.stdout + p.stderr)[-1500:]
                    status = "ok" if ok else f"exit {p.returncode}"
                except subprocess.TimeoutExpired as e:
                    ok, status = False, f"timeout after {args.timeout:.0f} s"
                    tail = ((e.stdout or b"").decode(errors="replace") + (e.stderr or b"").decode(errors="replace"))[-1500:]
                dt = time.monotonic() - t0
                ran += 1
                print(f"readme-test: {'PASS' if ok else 'FAIL'}  README.md:{line}: {cmd}  ({status}, {dt:.1f} s)", flush=True)
                if not ok:
                    failures.append(cmd)
                    print("    " + tail.replace("\n", "\n    "))
        dirty = sh(["git", "status", "--porcelain"], clone).stdout
        if dirty.strip():
            failures.append("git status --porcelain not empty after the README's commands")
            print("readme-test: FAIL  git status --porcelain after the README's commands:\n" + dirty)
        else:
            print("readme-test: PASS  git status --porcelain empty after the README's commands")
    finally:
        if args.keep:
            print(f"readme-test: checkout kept in {clone} (remove with `git worktree remove --force {clone}`)")
        else:
            sh(["git", "worktree", "remove", "--force", clone], repo, check=False)
            shutil.rmtree(tmp, ignore_errors=True)
            sh(["git", "worktree", "prune"], repo, check=False)
    print(f"readme-test: {ran} run, {skipped} skipped, {len(failures)} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
