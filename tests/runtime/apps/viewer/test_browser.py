"""The demo seen as a person sees it: ``demo --view`` on loopback, the page in a headless Chromium, a screenshot.

The page passes when the 3D view shows the hand (lit grey shells of the MuJoCo model against the view's solid
background) and the force and position plots show their lines (pixels in the DOF colours). The screenshot is
taken again every few seconds until it passes or the demo ends; the last one is kept in the test's folder. With
``TELEIMPEDANCE_VIEWER_SCREENSHOT`` set (how ``docs/viewer.png`` is made) it goes on after the demo while the
page catches up, and writes there the newest page that passed and shows a grasp (fingertips tinted by
force); ``TELEIMPEDANCE_VIEWER_DEMO_S`` makes the demo longer. The pixel
checks themselves are tested on pictures that must fail (the empty view) in ``test_pixel_checks.py``.
"""

from __future__ import annotations

import os
import shutil
import threading
import time
from pathlib import Path

import pytest

from teleimpedance.runtime.apps.demo.supervisor import run_demo
from tests.conftest import free_port
from tests.runtime.apps.viewer.browser import Browser, page_checks, require_browser
from tests.runtime.apps.viewer.conftest import loopback_rig

DEMO_S = float(os.environ.get("TELEIMPEDANCE_VIEWER_DEMO_S", "30"))  # longer for a picture of later grasps
PICTURE_AFTER_S = 60.0  # making the docs' picture: how long a slow (software-rendering) page may still catch up


@pytest.mark.timeout(180)
def test_the_demo_in_a_browser_shows_the_hand_and_its_plots(tmp_path):
    chromium, driver = require_browser()
    rig = loopback_rig(tmp_path)
    web, grpc = free_port(), free_port()
    url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
    out: dict = {}

    def demo():
        out["summary"] = run_demo(
            str(rig),
            tmp_path / "run",
            DEMO_S,
            headless=True,
            view=True,
            view_ports=(web, grpc),
        )

    runner = threading.Thread(target=demo, name="demo")
    runner.start()
    browser = None
    checks: list[dict] = []
    shot, passed = tmp_path / "viewer.png", tmp_path / "passed.png"
    target = os.environ.get("TELEIMPEDANCE_VIEWER_SCREENSHOT")
    try:
        browser = Browser(chromium, driver)
        end = time.monotonic() + 60
        while not _serving(web) and time.monotonic() < end and runner.is_alive():
            time.sleep(0.2)
        browser.open(url)
        started = time.monotonic()
        ended = None
        while True:
            if not runner.is_alive():  # the page goes on drawing what it has received: the docs' picture waits
                ended = ended or time.monotonic()
                if not target or time.monotonic() - ended > PICTURE_AFTER_S:
                    break
            time.sleep(3.0)
            png = browser.screenshot()
            shot.write_bytes(png)
            checks.append({"t_s": round(time.monotonic() - started, 1), **page_checks(png)})
            if checks[-1]["ok"]:
                if not target:
                    break
                if checks[-1]["grasp"] or not passed.exists():  # the docs' picture: the newest grasp shown
                    passed.write_bytes(png)
    finally:
        if browser is not None:
            browser.close()
        runner.join(DEMO_S + 90)
    if target and passed.exists():
        shutil.copy(passed, target)
    summary = out["summary"]
    assert summary["ok"], summary["error"]
    assert summary["viewer"].get("messages", 0) > 1000 and summary["viewer"]["device"] == "hand", summary["viewer"]
    assert any(c["ok"] for c in checks), f"the page never showed the hand and its plots: {checks} (see {shot})"


def _serving(port: int) -> bool:
    import socket

    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.5):
            return True
    except OSError:
        return False


def test_the_screenshot_in_the_docs_is_the_viewer():
    """docs/viewer.png is a screenshot of this test's page (kept in the repository for people to see)."""
    from tests.conftest import REPO_ROOT
    from tests.runtime.apps.viewer.browser import rgb

    png = (REPO_ROOT / "docs" / "viewer.png").read_bytes()
    assert page_checks(png)["ok"], page_checks(png)
    assert Path(REPO_ROOT / "docs" / "viewer.md").read_text().count("viewer.png") >= 1
    assert rgb(png).shape[1] >= 1000
