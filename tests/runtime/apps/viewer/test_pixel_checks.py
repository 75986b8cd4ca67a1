"""The browser test's own checks: they fail on pictures that do not show the hand or its lines, and a missing
browser is a skip with a reason only when ``.ci/run`` gave one (on CI without one it is a failure)."""

from __future__ import annotations

import numpy as np
import pytest

from teleimpedance.runtime.apps.viewer import layout
from teleimpedance.runtime.apps.viewer.rig_view import DOF_COLORS
from tests.runtime.apps.viewer import browser
from tests.runtime.apps.viewer.browser import MIN_HAND, MIN_LINES, TIME_PANEL_PX, TOP_BAR_PX

H, W = 720, 1152
CUT = {"top_px": TOP_BAR_PX, "bottom_px": TIME_PANEL_PX, "inset_px": 30}


def empty_page() -> np.ndarray:
    img = np.full((H, W, 3), 245, dtype=np.uint8)  # the light theme's panels
    x1 = round(layout.LEFT_SHARE * W)
    y0, y1 = TOP_BAR_PX, TOP_BAR_PX + round(layout.REGIONS["3d"][3] * (H - TOP_BAR_PX - TIME_PANEL_PX))
    img[y0:y1, :x1] = layout.BACKGROUND_3D
    img[y0 + 50 : y1 : 40, :x1] = (70, 72, 76)  # grid lines
    return img


def test_an_empty_3d_view_and_empty_plots_fail():
    img = empty_page()
    assert browser.fraction_bright_grey(browser.region(img, layout.REGIONS["3d"], **CUT)) < MIN_HAND
    for name in ("forces", "positions"):
        assert browser.fraction_near(browser.region(img, layout.REGIONS[name], **CUT), DOF_COLORS) < MIN_LINES


def test_a_grey_model_and_coloured_lines_pass():
    img = empty_page()
    h3 = H - TOP_BAR_PX - TIME_PANEL_PX
    img[TOP_BAR_PX + 120 : TOP_BAR_PX + 260, 150:260] = (200, 200, 206)  # the palm, lit
    y = TOP_BAR_PX + round(0.15 * h3)
    for k, color in enumerate(DOF_COLORS[:5]):
        img[y + 3 * k : y + 3 * k + 2, round(layout.LEFT_SHARE * W) + 40 : W - 40] = color  # five lines
    assert browser.fraction_bright_grey(browser.region(img, layout.REGIONS["3d"], **CUT)) >= MIN_HAND
    assert browser.fraction_near(browser.region(img, layout.REGIONS["forces"], **CUT), DOF_COLORS) >= MIN_LINES
    assert browser.fraction_near(browser.region(img, layout.REGIONS["positions"], **CUT), DOF_COLORS) < MIN_LINES


def test_a_missing_browser_skips_with_a_reason_or_fails_on_ci(monkeypatch):
    monkeypatch.setattr(browser.shutil, "which", lambda name: None)
    monkeypatch.delenv("CI", raising=False)
    monkeypatch.delenv("TELEIMPEDANCE_GUI_UNAVAILABLE", raising=False)
    with pytest.raises(pytest.skip.Exception, match="apt-get install -y chromium"):
        browser.require_browser()
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match=r"not installed on CI, and \.ci/run gave no reason"):
        browser.require_browser()
    monkeypatch.setenv("TELEIMPEDANCE_GUI_UNAVAILABLE", "apt-get install failed: no network")
    with pytest.raises(pytest.skip.Exception, match="no network"):
        browser.require_browser()
