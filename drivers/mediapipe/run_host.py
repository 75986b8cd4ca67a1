"""Start the MediaPipe tracker host in the tracker environment, where teleimpedance is not installed.

``<.venv-tracker>/bin/python drivers/mediapipe/run_host.py --ring NAME --config JSON --parent-pid PID``: makes the
repository's ``drivers/`` folder the package ``teleimpedance.drivers`` under an empty ``teleimpedance`` (nothing
else of teleimpedance: its dependencies, numpy 2 among them, do not exist there), so the host imports
``teleimpedance.drivers.mediapipe`` and ``teleimpedance.drivers.shm_ring`` as in the project, and runs
:func:`.host.main`. Imported in the project's environment it does nothing (the driver only needs its path).
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import types
from pathlib import Path

PACKAGE = "teleimpedance.drivers.mediapipe"


def load_package() -> types.ModuleType:
    """This folder as ``teleimpedance.drivers.mediapipe`` (already loaded: that one)."""
    if PACKAGE in sys.modules:
        return sys.modules[PACKAGE]
    drivers = Path(__file__).resolve().parent.parent
    if "teleimpedance" not in sys.modules:
        root = types.ModuleType("teleimpedance")
        root.__path__ = []
        sys.modules["teleimpedance"] = root
    if "teleimpedance.drivers" not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            "teleimpedance.drivers", drivers / "__init__.py", submodule_search_locations=[str(drivers)]
        )
        assert spec is not None and spec.loader is not None
        package = importlib.util.module_from_spec(spec)
        sys.modules["teleimpedance.drivers"] = package
        spec.loader.exec_module(package)  # an empty __init__: imports nothing
    return importlib.import_module(PACKAGE)


if __name__ == "__main__":
    load_package()
    sys.exit(importlib.import_module(f"{PACKAGE}.host").main())
