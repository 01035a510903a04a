"""Shared set-up: the CLI binary the Python results are compared with."""

import os
import shutil
import subprocess

import pytest


@pytest.fixture(scope="session")
def cli():
    """Run the famjoco CLI (``FAMJOCO_BIN``, as scripts/test.sh sets it) and return stdout."""
    exe = os.environ.get("FAMJOCO_BIN") or shutil.which("famjoco")
    if not exe:
        pytest.fail("FAMJOCO_BIN is not set and no famjoco on PATH: run through scripts/test.sh")

    def run(*args: str) -> str:
        return subprocess.run([exe, *args], check=True, capture_output=True, text=True).stdout

    return run
