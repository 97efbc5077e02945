"""Shared fixtures: tests run from the repository root (scenario paths are relative to
it) and compare against the release CLI, built here if needed."""

import json
import math
import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
CLI = ROOT / "target" / "release" / "stickslip"


@pytest.fixture(scope="session", autouse=True)
def repo_root():
    os.chdir(ROOT)
    return ROOT


@pytest.fixture(scope="session")
def cli():
    """Path of the release CLI (`cargo build --release --bin stickslip`, a no-op when fresh)."""
    subprocess.run(["cargo", "build", "--release", "--quiet", "--bin", "stickslip"], cwd=ROOT, check=True)
    assert CLI.exists(), CLI

    def call(*args, check=True):
        p = subprocess.run([str(CLI), *map(str, args)], cwd=ROOT, capture_output=True, text=True)
        if check and p.returncode != 0:
            raise AssertionError(f"stickslip {' '.join(map(str, args))} failed ({p.returncode}): {p.stderr}")
        return p

    return call


def json_value(v):
    """A Python metric as `run --json` writes it (non-finite numbers are null)."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def cli_json(cli, *args):
    return json.loads(cli(*args, "--json").stdout)
