"""Shared fixtures: the repository, the `vvc` binary the CLI comparisons run."""

import os
import pathlib
import shutil

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def repo() -> pathlib.Path:
    return REPO


def _binary(name: str) -> str:
    """The `name` command: $NAME_BIN, else the release build of this checkout
    ($CARGO_TARGET_DIR or target/), else `name` on PATH. `.ci/run` builds it."""
    candidates = []
    if os.environ.get(f"{name.upper()}_BIN"):
        candidates.append(pathlib.Path(os.environ[f"{name.upper()}_BIN"]))
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    candidates.append(target / "release" / name)
    for c in candidates:
        if c.is_file() and os.access(c, os.X_OK):
            return str(c)
    found = shutil.which(name)
    if found:
        return found
    pytest.fail(
        f"the {name} binary is needed to compare with its CLI: build it with "
        f"`cargo build --release -p {name}` or set {name.upper()}_BIN"
    )


@pytest.fixture(scope="session")
def vvc_bin() -> str:
    return _binary("vvc")


@pytest.fixture(scope="session")
def ess_bin() -> str:
    return _binary("ess")
