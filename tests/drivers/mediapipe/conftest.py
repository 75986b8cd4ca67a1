"""The tracker environment (.venv-tracker, `make tracker-env`) for the tests that run the real MediaPipe host.

Without it those tests skip, except under ``make test`` (``TELEIMPEDANCE_TRACKER_REQUIRED=1``, which builds the
environment first): there a missing environment is a failure, so CI cannot pass without running them."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from teleimpedance.drivers.mediapipe.tracker import tracker_python
from tests.conftest import REPO_ROOT

BOOT = REPO_ROOT / "drivers" / "mediapipe" / "run_host.py"


@pytest.fixture(scope="session")
def tracker_env() -> Path:
    python = tracker_python()
    if not python.exists():
        message = f"{python} is missing: run `make tracker-env`"
        if os.environ.get("TELEIMPEDANCE_TRACKER_REQUIRED"):
            pytest.fail(message)
        pytest.skip(message)
    return python


def run_in_tracker_env(python: Path, code: str, *args: str, timeout: float = 180.0) -> subprocess.CompletedProcess:
    """``code`` in the tracker environment with this repository's ``drivers/mediapipe`` loaded as its package."""
    prelude = f"import sys; sys.path.insert(0, {str(BOOT.parent)!r}); import run_host; run_host.load_package()\n"
    return subprocess.run(
        [str(python), "-c", prelude + code, *args], capture_output=True, text=True, timeout=timeout, cwd=REPO_ROOT
    )
