"""The CLI the results are held to: MARKERSKIN_BIN, else the repository's debug build."""

import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def cli():
    binary = pathlib.Path(os.environ.get("MARKERSKIN_BIN", REPO / "target" / "debug" / "markerskin"))
    assert binary.exists(), f"{binary} is not there: build the CLI (cargo build) or set MARKERSKIN_BIN"

    def run(*args):
        done = subprocess.run([str(binary), *map(str, args)], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        return done

    return run


@pytest.fixture(scope="session")
def gpu_required():
    return os.environ.get("MARKERSKIN_REQUIRE_GPU") == "1"
