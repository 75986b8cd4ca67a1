"""A headless Chromium driven over the W3C WebDriver protocol (chromedriver), with the standard library only,
and the pixel statistics the browser test reads from its screenshots.

What must hold: :func:`require_browser` returns the two executables, or skips with the reason ``.ci/run`` gave
for not installing them (``TELEIMPEDANCE_GUI_UNAVAILABLE``), or fails on CI (``CI`` set) when they are missing
without a reason: a browser test that CI silently skips is a defect. The browser runs at nice 15 (the demo's
daemons at 0 and the viewer at 10 keep the CPU they need: SwiftShader renders WebGL on the CPU here). Every
process it starts is ended by :meth:`Browser.close`.
"""

from __future__ import annotations

import base64
import io
import json
import os
import shutil
import subprocess
import tempfile
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

from teleimpedance.runtime.apps.viewer import layout
from teleimpedance.runtime.apps.viewer.rig_view import DOF_COLORS
from tests.conftest import free_port

CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--enable-unsafe-swiftshader",  # WebGL in software (no GPU here); the page is our own, on loopback
]
INSTALL = "apt-get install -y chromium chromium-driver xvfb"


def require_gui_tool(*names: str) -> list[str]:
    found = [shutil.which(n) for n in names]
    if all(found):
        return [str(f) for f in found]
    missing = ", ".join(n for n, f in zip(names, found, strict=True) if not f)
    reason = os.environ.get("TELEIMPEDANCE_GUI_UNAVAILABLE")
    if reason:
        pytest.skip(f"{missing} not installed: {reason}")
    if os.environ.get("CI"):
        pytest.fail(f"{missing} not installed on CI, and .ci/run gave no reason: it installs them ({INSTALL})")
    pytest.skip(f"{missing} not installed: `{INSTALL}` (.ci/run does it on CI)")


def require_browser() -> tuple[str, str]:
    chromium, driver = require_gui_tool("chromium", "chromedriver")
    return chromium, driver


class Browser:
    """One chromedriver and one headless Chromium session."""

    def __init__(self, chromium: str, driver: str, *, width: int = 1152, height: int = 860) -> None:
        self.port = free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.profile = tempfile.mkdtemp(prefix="teleimpedance-chromium-")
        self.driver = subprocess.Popen(
            ["nice", "-n", "15", driver, f"--port={self.port}"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        self.session = None
        end = time.monotonic() + 20
        while True:
            try:
                self._call("GET", "/status")
                break
            except OSError:
                if time.monotonic() > end or self.driver.poll() is not None:
                    self.close()
                    raise RuntimeError("chromedriver did not start") from None
                time.sleep(0.1)
        args = [*CHROMIUM_FLAGS, f"--user-data-dir={self.profile}", f"--window-size={width},{height}"]
        caps = {
            "browserName": "chrome",
            "pageLoadStrategy": "eager",
            "goog:chromeOptions": {"binary": chromium, "args": args},
        }
        self.session = self._call("POST", "/session", {"capabilities": {"alwaysMatch": caps}})["value"]["sessionId"]

    def _call(self, method: str, path: str, body: dict | None = None, timeout: float = 60.0) -> dict:
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(
            self.base + path, data=data, method=method, headers={"Content-Type": "application/json"}
        )
        try:
            with urllib.request.urlopen(req, timeout=timeout) as f:
                return json.loads(f.read())
        except urllib.error.HTTPError as exc:
            raise RuntimeError(f"webdriver {method} {path}: {exc.code} {exc.read()[:500]!r}") from None

    def open(self, url: str) -> None:
        self._call("POST", f"/session/{self.session}/url", {"url": url})

    def screenshot(self) -> bytes:
        """The page as PNG bytes."""
        return base64.b64decode(self._call("GET", f"/session/{self.session}/screenshot")["value"])

    def close(self) -> None:
        if self.session is not None:
            try:
                self._call("DELETE", f"/session/{self.session}", timeout=20)
            except (OSError, RuntimeError):
                pass
            self.session = None
        if self.driver.poll() is None:
            self.driver.terminate()
            try:
                self.driver.wait(10)
            except subprocess.TimeoutExpired:
                self.driver.kill()
        shutil.rmtree(self.profile, ignore_errors=True)


# ------------------------------------------------------------------------------------------ pixel statistics
def rgb(png: bytes) -> np.ndarray:
    """(h, w, 3) uint8 of a PNG."""
    import matplotlib.image

    img = matplotlib.image.imread(io.BytesIO(png), format="png")
    return np.round(img[:, :, :3] * 255).astype(np.uint8)


def region(img: np.ndarray, box: tuple[float, float, float, float], *, top_px: int, bottom_px: int, inset_px: int):
    """The part of ``img`` that ``box`` (fractions of the viewport below the top bar and above the time
    panel: left, top, right, bottom) covers, ``inset_px`` in from every side (title bars, axes)."""
    h, w = img.shape[:2]
    vh = h - top_px - bottom_px
    x0, y0, x1, y1 = box
    return img[
        top_px + round(y0 * vh) + inset_px : top_px + round(y1 * vh) - inset_px,
        round(x0 * w) + inset_px : round(x1 * w) - inset_px,
    ]


def fraction_near(pixels: np.ndarray, colors, tolerance: float = 40.0) -> float:
    """Share of ``pixels`` within ``tolerance`` (RGB distance) of any of ``colors``."""
    px = pixels.reshape(-1, 3).astype(float)
    near = np.zeros(len(px), dtype=bool)
    for c in colors:
        near |= np.linalg.norm(px - np.asarray(c, dtype=float), axis=1) < tolerance
    return float(near.mean()) if len(px) else 0.0


def fraction_bright_grey(pixels: np.ndarray, floor: int = 110, spread: int = 45) -> float:
    """Share of ``pixels`` that are lit grey (the model's shells): every channel ≥ ``floor``, channels within
    ``spread`` of each other. The 3D view's background and grid are darker, the fingertip heat is not grey."""
    px = pixels.reshape(-1, 3).astype(int)
    lit = (px.min(axis=1) >= floor) & (px.max(axis=1) - px.min(axis=1) <= spread)
    return float(lit.mean()) if len(px) else 0.0


# ------------------------------------------------------------------------------------------ the page's checks
TOP_BAR_PX = 36  # Rerun's top bar (logo, warnings, latency)
TIME_PANEL_PX = 32  # the collapsed time panel
MIN_HAND = 0.01  # share of the 3D view's pixels that are the lit model (measured: 15-17 %; an empty view: 0)
MIN_TINT = 0.0005  # share of the 3D view's pixels that are fingertips tinted by contact (a grasp on the page)
MIN_LINES = 0.004  # share of a plot's pixels in the DOF colours (measured: 0.5-4 %; an empty plot: 0)


def page_checks(png: bytes) -> dict:
    """The verdict on one screenshot: the share of lit-grey pixels in the 3D view and of pixels in the DOF
    colours in the force and position plots, and whether each reaches its floor."""
    img = rgb(png)
    cut = {"top_px": TOP_BAR_PX, "bottom_px": TIME_PANEL_PX}
    hand = fraction_bright_grey(region(img, layout.REGIONS["3d"], inset_px=30, **cut))
    forces = fraction_near(region(img, layout.REGIONS["forces"], inset_px=30, **cut), DOF_COLORS[:5])
    positions = fraction_near(region(img, layout.REGIONS["positions"], inset_px=30, **cut), DOF_COLORS)
    px = region(img, layout.REGIONS["3d"], inset_px=30, **cut).reshape(-1, 3).astype(int)
    tinted = float(((px[:, 0] > px[:, 1] + 50) & (px[:, 0] > 120)).mean())  # fingertips in contact: reddish
    return {
        "grasp": tinted >= MIN_TINT,
        "hand": hand,
        "forces": forces,
        "positions": positions,
        "ok": hand >= MIN_HAND and forces >= MIN_LINES and positions >= MIN_LINES,
    }
