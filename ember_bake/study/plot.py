"""``study.png``: error against cost (the bake's CPU time, ``report.COST``), one point per setting, the
Pareto front marked, one panel per error measure; log-log axes. Drawn with matplotlib (the Agg backend, no
display needed); the legend under the panels lists every setting's CPU and wall time.
"""
from __future__ import annotations

import math

import numpy as np

from ember_bake.study.metrics import pareto_front
from ember_bake.study.report import COST

PANELS = (("trajectory_rms", "same-id trajectory rms (m), first 1 s"), ("max_height_w1", "max height w1 (m)"),
          ("landing_w1", "landing position w1 (m)"), ("centreline_T_rel", "centreline ΔT rel. l2"),
          ("centreline_v_rel", "centreline v rel. l2"), ("heat_rel", "domain heat rel. rms"))
COLUMNS = 3
PANEL_W, PANEL_H = 360, 250   # pixels of one panel (at DPI)
LEGEND_LINE = 16              # pixels a legend line
DPI = 100
AXIS_COLOURS = ["tab:blue", "tab:red", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:gray",
                "tab:olive", "tab:cyan", "tab:orange"]


def _short(row) -> str:
    value = str(row["value"])
    return {"semi_lagrangian": "sl", "maccormack": "mc", "exponential": "exp",
            "exponential_midpoint": "mid", "adaptive": "adapt"}.get(value, value)[:9]


def _float(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _panel(ax, key, title, settings, axes) -> None:
    costs = np.array([_float(r[COST]) for r in settings], float)
    errors = np.array([_float(r.get(key)) for r in settings], float)
    positive = errors[np.isfinite(errors) & (errors > 0)]
    floor = positive.min() / 3 if len(positive) else 1e-6
    shown = np.where(np.isfinite(errors) & (errors <= 0), floor, errors)  # "equal to the reference"
    ok = np.isfinite(shown) & np.isfinite(costs) & (costs > 0)
    ax.set_title(title, fontsize=9, loc="left")
    ax.set_xlabel("bake CPU time (s)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, which="major", color="0.85", linewidth=0.6)
    if not ok.any():
        ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", va="center", color="0.5")
        ax.set_xticks([])
        ax.set_yticks([])
        return
    ax.set_xscale("log")
    ax.set_yscale("log")
    front = pareto_front(np.where(ok, costs, np.inf), np.where(ok, shown, np.inf)) & ok
    order = [i for i in np.argsort(costs) if front[i]]
    ax.plot(costs[order], shown[order], color="black", linewidth=1.5, zorder=2)
    for i, row in enumerate(settings):
        if not ok[i]:
            continue
        colour = AXIS_COLOURS[axes.index(row["axis"]) % len(AXIS_COLOURS)]
        ax.scatter([costs[i]], [shown[i]], s=30, color=colour, zorder=3)
        if front[i]:
            ax.scatter([costs[i]], [shown[i]], s=110, facecolors="none", edgecolors="black", linewidths=1.0,
                       zorder=4)
        ax.annotate(_short(row), (costs[i], shown[i]), xytext=(6, 2), textcoords="offset points", fontsize=7,
                    color=colour)
    ax.margins(x=0.25, y=0.15)


def plot_study(path, table) -> str:
    """Write the panels to ``path`` (PNG, ``COLUMNS * PANEL_W`` pixels wide); returns the path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    settings = [r for r in table if r["axis"] != "reference"]
    axes = sorted({r["axis"] for r in settings}, key=lambda a: (a != "quality", a))
    rows_count = math.ceil(len(PANELS) / COLUMNS)
    legend_h = LEGEND_LINE * (len(table) + 2)
    width, height = PANEL_W * COLUMNS, PANEL_H * rows_count + legend_h
    figure = Figure(figsize=(width / DPI, height / DPI), dpi=DPI)
    FigureCanvasAgg(figure)  # the Agg backend for this figure only (pyplot's global backend is left alone)
    panels_bottom = legend_h / height
    grid = figure.add_gridspec(rows_count, COLUMNS, left=0.06, right=0.99, top=0.97, bottom=panels_bottom + 0.07,
                               wspace=0.25, hspace=0.45)
    for n, (key, title) in enumerate(PANELS):
        _panel(figure.add_subplot(grid[n // COLUMNS, n % COLUMNS]), key, title, settings, axes)
    lines = ["circled: Pareto front (no setting is both faster and more accurate), joined by the line; "
             "errors against the reference bake."]
    colours = ["black"]
    for row in settings:
        lines.append(f"{row['name']}: {_float(row['cpu_s']):.3g} s CPU, {_float(row['wall_s']):.3g} s wall")
        colours.append(AXIS_COLOURS[axes.index(row["axis"]) % len(AXIS_COLOURS)])
    for n, (line, colour) in enumerate(zip(lines, colours)):
        y = 1 - (6 + LEGEND_LINE * (n + 0.5) + PANEL_H * rows_count) / height
        marker = "" if n == 0 else "●  "
        figure.text(10 / width, y, marker + line, fontsize=8, color="black" if n == 0 else colour, va="center")
    figure.savefig(path, format="png", dpi=DPI)
    return str(path)
