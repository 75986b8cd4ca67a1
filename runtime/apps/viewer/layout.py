"""The viewer's page: which views, where, showing which entities (a Rerun blueprint per follower device).

Hand follower: the 3D hand, the mode lanes and the events on the left (2/5 of the width); on the right, from the
top, fingertip forces with the 0.15 N contact line, commanded vs measured joint positions, F_r beside K_r/K_s,
and latency beside loop timing. Arm follower: the 3D arm with its target and wrench on the left; end-effector
position (measured vs target), stiffness (commanded vs in force) beside the EMG co-contraction ā, the
external force, latency beside loop timing on the right.

What must hold: every entity the :class:`~.rig_view.RigView` writes is in exactly one view; the layout is fixed
(shares, not auto-layout), so a screenshot's regions are where :data:`REGIONS` says (fractions of the viewport
below Rerun's top bar: ``(left, top, right, bottom)``). Live views show a sliding window of ``window_s``
seconds; a recording shows all of it.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from teleimpedance.runtime.apps.viewer.series import TIMELINE

#: The 3D view's solid background (RGB): a screenshot test tells the model's pixels from it.
BACKGROUND_3D = (24, 26, 30)
LEFT_SHARE = 2 / 5
#: Hand layout regions, fractions of the viewport (left, top, right, bottom), for tests and for people.
REGIONS = {
    "3d": (0.0, 0.0, LEFT_SHARE, 0.60),
    "forces": (LEFT_SHARE, 0.0, 1.0, 0.25),
    "positions": (LEFT_SHARE, 0.25, 1.0, 0.50),
}

_HAND_EYE = rrb.archetypes.EyeControls3D(position=(0.20, -0.16, 0.37), look_target=(0.02, 0.0, 0.29), eye_up=(0, 0, 1))
_ARM_EYE = rrb.archetypes.EyeControls3D(position=(1.25, -1.05, 0.85), look_target=(0.3, 0.0, 0.12), eye_up=(0, 0, 1))


def _window(window_s: float | None) -> list[rrb.VisibleTimeRange] | None:
    if window_s is None:
        return None
    return [
        rrb.VisibleTimeRange(
            TIMELINE,
            start=rrb.TimeRangeBoundary.cursor_relative(seconds=-window_s),
            end=rrb.TimeRangeBoundary.cursor_relative(),
        )
    ]


def _plot(name: str, window: list | None, *, origin: str | None = None, contents: list[str] | None = None):
    kwargs: dict = {"name": name, "time_ranges": window, "plot_legend": rrb.PlotLegend(corner="LeftTop")}
    if origin is not None:
        kwargs["origin"] = origin
    if contents is not None:
        kwargs["contents"] = contents
    return rrb.TimeSeriesView(**kwargs)


def _left(title: str, eye) -> rrb.Vertical:
    return rrb.Vertical(
        rrb.Spatial3DView(
            origin="/follower",
            name=title,
            background=rrb.archetypes.Background(kind="SolidColor", color=BACKGROUND_3D),
            eye_controls=eye,
        ),
        rrb.StateTimelineView(origin="/modes", name="modes"),
        rrb.TextLogView(origin="/events", name="events (watchdog, modes, contact, vibration, presence)"),
        row_shares=[0.60, 0.14, 0.26],
    )


def _latency_timing(window) -> rrb.Horizontal:
    return rrb.Horizontal(
        _plot("latency (ms)", window, origin="/latency"),
        _plot("loop timing (µs)", window, origin="/timing"),
    )


def hand_blueprint(window_s: float | None = 10.0, *, live: bool = True) -> rrb.Blueprint:
    w = _window(window_s)
    right = rrb.Vertical(
        _plot("fingertip forces (N), contact at 0.15 N", w, origin="/forces"),
        _plot("joint positions (rad): commanded (thin) vs measured", w, origin="/positions"),
        rrb.Horizontal(
            _plot("F_r: identified reference force (N)", w, origin="/identification/F_r"),
            _plot("K_r (identified), K_s (in use)", w, contents=["/identification/K_r", "/identification/K_s"]),
        ),
        _latency_timing(w),
    )
    return _blueprint(_left("follower hand (MuJoCo model, reported joint positions)", _HAND_EYE), right, live)


def arm_blueprint(window_s: float | None = 10.0, *, live: bool = True) -> rrb.Blueprint:
    w = _window(window_s)
    right = rrb.Vertical(
        _plot("end effector (m): target (thin) vs measured", w, origin="/arm/position"),
        rrb.Horizontal(
            _plot("stiffness (N/m): commanded (thin) vs in force", w, origin="/arm/stiffness"),
            _plot("EMG co-contraction ā", w, origin="/emg"),
        ),
        _plot("external force at the end effector (N)", w, origin="/arm/wrench"),
        _latency_timing(w),
    )
    return _blueprint(_left("follower arm (MuJoCo model, joints from the reported pose)", _ARM_EYE), right, live)


def _blueprint(left, right, live: bool) -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(left, right, column_shares=[LEFT_SHARE, 1 - LEFT_SHARE]),
        rrb.BlueprintPanel(state="hidden"),
        rrb.SelectionPanel(state="hidden"),
        rrb.TimePanel(state="collapsed" if live else "expanded"),
        auto_layout=False,
        auto_views=False,
    )
