"""Shared fixtures of the Python tests: the repository root and the CLI."""

import json
import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def root() -> pathlib.Path:
    return ROOT


@pytest.fixture(scope="session")
def cli():
    """Runs the command-line program (ACTIVESENSE_CLI, or target/release/activesense) and parses its JSON."""
    exe = os.environ.get("ACTIVESENSE_CLI", str(ROOT / "target" / "release" / "activesense"))
    if not os.path.exists(exe):
        pytest.fail(f"the CLI {exe} is missing: build it with `cargo build --release` or set ACTIVESENSE_CLI")

    def run(*args: str):
        out = subprocess.run([exe, *args, "--json"], cwd=ROOT, capture_output=True, text=True, check=True)
        return json.loads(out.stdout)

    return run
