"""Default Rerun blueprints (view layouts) embedded in drivex's recordings.

Built in one place so the entity paths used by the loggers and the views that show them stay in sync.
"""

from __future__ import annotations

from collections.abc import Iterable

import rerun as rr
import rerun.blueprint as rrb

# Entity paths of an explanation recording (see viewers.rerun_log).
FRAME = "video/frame"
MAPS = ("bottom_up", "top_down", "fused")
DETECTOR = "detector"
"""The hazard detector's map, a fourth map for runs whose state has the ``hazard`` part."""
MAP_TITLES = {"bottom_up": "Bottom-up", "top_down": "Top-down", "fused": "Fused", DETECTOR: "Hazard detector"}
ATTENTION = "video/attention"
PREDICTED = "video/fixation/predicted"
GROUND_TRUTH = "video/fixation/ground_truth"
HAZARD = "video/hazard"
SCORE = "score"
DOMAIN = "domain"
EVENTS = "events"


def map_path(name: str) -> str:
    """Entity path of one attention map (``name`` in :data:`MAPS`, or :data:`DETECTOR`)."""
    return f"{ATTENTION}/{name}"


def map_names(detector: bool = False) -> tuple[str, ...]:
    """The maps of an explanation recording: :data:`MAPS`, and :data:`DETECTOR` fourth with ``detector``."""
    return (*MAPS, DETECTOR) if detector else MAPS


def explanation_blueprint(detector: bool = False) -> rrb.Blueprint:
    """Frame with the fused overlay and fixations on top, the three maps in a row (with ``detector`` the
    hazard detector's map fourth), the score below with the domain shift beside it.

    The single-map views show their map opaque (a per-view override of the logged opacity 0.5) with the
    fixations on it, so each map is readable alone.
    """
    main = rrb.Spatial2DView(
        name="Frame + fused attention",
        origin="/video",
        contents=[f"/{FRAME}", f"/{map_path('fused')}", "/video/fixation/**", f"/{HAZARD}"],
    )
    singles = [
        rrb.Spatial2DView(
            name=MAP_TITLES[m],
            origin="/video",
            contents=[f"/{map_path(m)}", "/video/fixation/**"],
            overrides={f"/{map_path(m)}": rr.EncodedImage.from_fields(opacity=1.0).visualizer()},
        )
        for m in map_names(detector)
    ]
    score = rrb.TimeSeriesView(
        name="Accident score",
        origin=f"/{SCORE}",
        axis_y=rrb.ScalarAxis(range=(0.0, 1.0)),
        plot_legend=rrb.PlotLegend(corner="LeftTop"),
    )
    domain = rrb.TimeSeriesView(
        name="Domain shift (1 = held-out 99th percentile)",
        origin=f"/{DOMAIN}",
        plot_legend=rrb.PlotLegend(corner="LeftTop"),
    )
    return rrb.Blueprint(
        rrb.Vertical(main, rrb.Horizontal(*singles), rrb.Horizontal(score, domain, column_shares=[3, 1]),
                     row_shares=[3, 1.6, 1.4]),
        rrb.TimePanel(timeline="frame", state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        collapse_panels=False,
    )


def training_blueprint(series: Iterable[str]) -> rrb.Blueprint:
    """One time-series view per series entity path (``"losses/critic"``), a grid per top-level group in tabs.

    Losses differ by orders of magnitude (critic vs alpha), so each gets its own y axis.
    """
    groups: dict[str, list[str]] = {}
    for path in series:
        groups.setdefault(path.split("/", 1)[0], []).append(path)
    tabs = [
        rrb.Grid(*[rrb.TimeSeriesView(name=p.split("/", 1)[-1], origin=f"/{p}") for p in paths], name=group)
        for group, paths in groups.items()
    ]
    return rrb.Blueprint(
        rrb.Tabs(*tabs) if tabs else rrb.Grid(),
        rrb.TimePanel(timeline="step"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
    )
