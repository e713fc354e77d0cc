"""The benchmark figures read as figures for a paper: every panel titled and labelled, a colour per
series, and legends beside the data, not on it. Each is drawn again from its committed results page."""

from __future__ import annotations

import json

import matplotlib
import pytest
from benchmarks import engine_throughput, random_layouts, scaling, swarm
from benchmarks.common import RESULTS
from matplotlib.figure import Figure

matplotlib.use("Agg")


@pytest.fixture
def drawn(monkeypatch) -> list[Figure]:
    """The figures the plot functions save, kept instead of written."""
    figures: list[Figure] = []
    monkeypatch.setattr(Figure, "savefig", lambda self, *a, **k: figures.append(self))
    return figures


def _apart(fig: Figure, legend, ax) -> bool:
    fig.canvas.draw()
    box, panel = legend.get_window_extent(), ax.get_window_extent()
    return not box.overlaps(panel)


def _colours(ax) -> list[str]:
    return [str(line.get_color()) for line in ax.lines]


def test_engine_throughput_has_a_panel_per_team_size_and_a_colour_per_series(drawn, tmp_path):
    rows = engine_throughput.rows_of(RESULTS / "engine.md")
    engine_throughput.plot(rows, tmp_path / "engine.png")
    (fig,) = drawn
    assert [ax.get_title() for ax in fig.axes] == ["one UAV (paper-single)", "four UAVs (paper-kcov)"]
    for ax, n in zip(fig.axes, (1, 4)):
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert len(labels) == sum(name.endswith(f"n = {n}") for name in rows) == len(set(labels))
        assert len(set(_colours(ax))) == len(ax.lines)  # no two series share a colour
        assert _apart(fig, ax.get_legend(), ax)
        assert ax.get_xlabel() == "environments stepped together (B)"
    assert fig.axes[0].get_ylabel().startswith("UAV-steps per second")


def test_scaling_panels_are_titled_in_microseconds_with_their_sizes_as_ticks(drawn, tmp_path):
    sweeps, oracle_n, oracle_s = scaling.read(RESULTS / "scaling.md")
    scaling.plot(sweeps, oracle_n, oracle_s, tmp_path)
    (fig,) = drawn
    assert len(fig.axes) == len(sweeps) + 1
    for ax, (sizes, _) in zip(fig.axes, sweeps.values()):
        assert ax.get_title() and ax.get_ylabel() == "µs per environment-step"
        assert [t.get_text() for t in ax.get_xticklabels()] == [str(v) for v in sizes]
    assert "oracle" in fig.axes[-1].get_title() and fig.axes[-1].get_ylabel() == "seconds per program"


def test_random_layout_figures_label_every_panel_and_the_bar(drawn):
    rows = json.loads((RESULTS / "random_layouts.json").read_text())
    random_layouts._figures(rows)
    histograms, curve = drawn
    assert all(ax.get_ylabel() == "layouts" for ax in histograms.axes)
    (ax,) = curve.axes
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "0.95 of the optimum" in labels
    assert _apart(curve, ax.get_legend(), ax)
    by_recipe: dict[str, set] = {}
    for line, label in zip(ax.lines, labels):
        by_recipe.setdefault(label.split(",")[0], set()).add(str(line.get_color()))
    recipes = [r for r in by_recipe if r != "0.95 of the optimum"]
    assert all(len(by_recipe[r]) == 1 for r in recipes)  # one colour per recipe, its seeds by line style
    assert len({next(iter(by_recipe[r])) for r in recipes}) == len(recipes)  # and none shared


def test_the_swarm_ladder_has_both_scores_against_n_and_a_legend_below(drawn):
    saved = json.loads((RESULTS / "swarm.json").read_text())
    swarm.plot(saved)
    curves = saved["curves"]
    (fig,) = drawn
    left, right = fig.axes
    assert left.get_title().startswith("(a)") and right.get_title().startswith("(b)")
    assert left.get_xlabel() == right.get_xlabel() == "UAVs n"
    assert right.get_ylabel() == saved["return_axis"] == swarm.RETURN_AXES[True]  # the ladder's bounds are kept
    assert "bound" in right.get_title()
    assert [t.get_text() for t in fig.legends[0].get_texts()] == list(curves)
    assert len({str(line.get_color()) for line in left.lines}) == len(curves)
    fig.canvas.draw()
    assert fig.legends[0].get_window_extent().y1 <= left.get_window_extent().y0  # under the panels
    learned = [line for line in left.lines if swarm._learned(str(line.get_label()))]
    others = [line for line in left.lines if line not in learned]
    assert learned and min(line.get_zorder() for line in learned) > max(line.get_zorder() for line in others)
