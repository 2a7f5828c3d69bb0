"""Default layouts, stored in each recording so that it opens ready to read.

Every view is a 3-D scene on the left (about 60 % of the width) and its time series on
the right, with the time panel on the ``time`` timeline (seconds); ``frame`` is the other
timeline, one click away. Entity paths are the ones the views write (see their modules).
"""

from __future__ import annotations

from typing import Any


def _time_panel() -> Any:
    import rerun.blueprint as rrb

    return rrb.TimePanel(timeline="time", expanded=True)


def dataset_blueprint(with_belief: bool) -> Any:
    """Scene + hand trajectory (+ belief) | sensation, (U, ESS, error) plots, event log."""
    import rerun.blueprint as rrb

    plots: list[Any] = [rrb.TimeSeriesView(origin="plots/sensation", name="sensation")]
    if with_belief:
        plots += [
            rrb.TimeSeriesView(origin="plots/belief/entropy", name="uncertainty U (nats)"),
            rrb.TimeSeriesView(origin="plots/belief/ess", name="effective sample size"),
            rrb.TimeSeriesView(origin="plots/belief/error", name="error |x̂ - x| and sigma_max (m)"),
        ]
    else:
        plots.append(rrb.TimeSeriesView(origin="plots/hand", name="hand speed (m/s)"))
    plots.append(rrb.Tabs(rrb.TextLogView(origin="log", name="events"),
                          rrb.TextDocumentView(origin="log/episode", name="episode")))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="scene"),
            rrb.Vertical(*plots),
            column_shares=[3, 2],
        ),
        _time_panel(),
        collapse_panels=False,
    )


def model_blueprint() -> Any:
    """GMM position slice and conditional modes | component weights (bar chart)."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="policy model"),
            rrb.Vertical(
                rrb.BarChartView(origin="plots/model/weights", name="component weights"),
                rrb.TimeSeriesView(origin="plots/modes", name="modes per belief vs U level"),
                rrb.Tabs(rrb.TextLogView(origin="log", name="U levels"),
                         rrb.TextDocumentView(origin="log/model", name="model")),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="u_level", expanded=True),
    )


def rollout_blueprint() -> Any:
    """Arm, tip vs belief, particles, modes | U, contact force, error plots, events."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="rollout"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="plots/belief/entropy", name="uncertainty U"),
                rrb.TimeSeriesView(origin="plots/contact", name="contact force (N)"),
                rrb.TimeSeriesView(origin="plots/belief/error", name="error |x̂ - x| (m)"),
                rrb.Tabs(rrb.TimeSeriesView(origin="plots/sensation", name="sensation"),
                         rrb.TimeSeriesView(origin="plots/policy", name="speed, active modes")),
                rrb.TextLogView(origin="log", name="events"),
            ),
            column_shares=[3, 2],
        ),
        _time_panel(),
    )


def view_origins(blueprint: Any) -> list[str]:
    """The origin of every view in ``blueprint`` (for checks that each shows something)."""
    out: list[str] = []

    def walk(node: Any) -> None:
        if hasattr(node, "origin"):
            out.append(str(node.origin))
        for child in getattr(node, "contents", None) or ():
            walk(child)

    walk(blueprint.root_container)
    return out
