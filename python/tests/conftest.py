"""Shared fixtures: the repository, the release binaries the Python results
are checked against, and the rows of docs/errors.md."""

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _bin_dir() -> Path:
    return Path(os.environ.get("VOI_BIN_DIR", ROOT / "target" / "release"))


@pytest.fixture(scope="session")
def cli():
    """Runs a release binary of the workspace (dp_solve, simulate, certify). Built
    with cargo when missing (python/test.sh builds them first, so that
    they match the sources)."""
    bins = _bin_dir()
    if not all((bins / b).exists() for b in ("dp_solve", "simulate", "certify")):
        # The parity tests are the point of this fixture: without the
        # binaries they fail rather than pass by skipping.
        if shutil.which("cargo") is None:
            pytest.fail("no cargo to build the release binaries (python/test.sh builds them)")
        subprocess.run(
            ["nice", "-n", "10", "cargo", "build", "--release", "--bin", "dp_solve", "--bin", "simulate", "--bin", "certify"],
            cwd=ROOT,
            check=True,
        )

    def run(name, *args, check=True):
        return subprocess.run(
            [str(bins / name), *map(str, args)],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=check,
        )

    return run


def _error_rows():
    """docs/errors.md: input class -> message (without `error: `/`warning: `)."""
    text = (ROOT / "docs" / "errors.md").read_text()
    rows = {}
    for line in text.splitlines():
        if not line.startswith("| ") or "`` " not in line:
            continue
        cls = line[2:].split(" | ", 1)[0].strip()
        m = re.search(r"`` (?:error|warning): (.*?) ``", line)
        if m:
            rows[cls] = m.group(1).replace("\\|", "|")
    return rows


@pytest.fixture(scope="session")
def error_rows():
    return _error_rows()


@pytest.fixture(scope="session")
def bad_inputs():
    return ROOT / "experiments" / "tests" / "bad_inputs"
