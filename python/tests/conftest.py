"""Shared fixtures: the repository, the `vvc` binary the CLI comparisons run."""

import os
import pathlib
import shutil

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def repo() -> pathlib.Path:
    return REPO


@pytest.fixture(scope="session")
def vvc_bin() -> str:
    """The `vvc` command: $VVC_BIN, else the release build of this checkout
    ($CARGO_TARGET_DIR or target/), else `vvc` on PATH. `.ci/run` builds it."""
    candidates = []
    if os.environ.get("VVC_BIN"):
        candidates.append(pathlib.Path(os.environ["VVC_BIN"]))
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    candidates.append(target / "release" / "vvc")
    for c in candidates:
        if c.is_file() and os.access(c, os.X_OK):
            return str(c)
    found = shutil.which("vvc")
    if found:
        return found
    pytest.fail(
        "the vvc binary is needed to compare with the CLI: build it with "
        "`cargo build --release -p vvc` or set VVC_BIN"
    )
