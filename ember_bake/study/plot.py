"""``study.png``: error against cost (the bake's CPU time, ``report.COST``), one point per setting, the
Pareto front marked, one panel per error measure; log-log axes.

Drawn with numpy into an RGB array and written by the project's own PNG writer (``ember_bake.dcc.images``)
with its bitmap font: matplotlib from PyPI pulls NumPy 2, which breaks Debian's pyopenvdb in this venv
(docs/accuracy.md), and a scatter plot needs little more than points, lines and labels.
"""
from __future__ import annotations

import math

import numpy as np

from ember_bake.dcc.font import stamp
from ember_bake.dcc.images import write_png
from ember_bake.study.metrics import pareto_front
from ember_bake.study.report import COST

PANELS = (("trajectory_rms", "same-id trajectory rms (m), first 1 s"), ("max_height_w1", "max height w1 (m)"),
          ("landing_w1", "landing position w1 (m)"), ("centreline_T_rel", "centreline dt rel. l2"),
          ("centreline_v_rel", "centreline v rel. l2"), ("heat_rel", "domain heat rel. rms"))
PANEL_W, PANEL_H = 360, 250
MARGIN_L, MARGIN_R, MARGIN_T, MARGIN_B = 58, 14, 22, 34
AXIS_COLOURS = [(31, 119, 180), (214, 39, 40), (44, 160, 44), (148, 103, 189), (140, 86, 75), (227, 119, 194),
                (127, 127, 127), (188, 189, 34), (23, 190, 207), (255, 127, 14)]


class Canvas:
    def __init__(self, width, height):
        self.image = np.full((height, width, 3), 255, np.uint8)

    def text(self, text, x, y, colour=(0, 0, 0)):
        mask = np.zeros(self.image.shape[:2], bool)
        stamp(mask, text.lower(), int(x), int(y))
        self.image[mask] = colour

    def line(self, x0, y0, x1, y1, colour, width=1):
        count = int(max(abs(x1 - x0), abs(y1 - y0))) + 1
        xs = np.linspace(x0, x1, count).round().astype(int)
        ys = np.linspace(y0, y1, count).round().astype(int)
        for dx in range(-(width // 2), width - width // 2):
            self._set(xs + dx, ys, colour)
            self._set(xs, ys + dx, colour)

    def _set(self, xs, ys, colour):
        h, w = self.image.shape[:2]
        keep = (xs >= 0) & (xs < w) & (ys >= 0) & (ys < h)
        self.image[ys[keep], xs[keep]] = colour

    def disc(self, x, y, radius, colour, filled=True):
        r = int(math.ceil(radius)) + 1
        yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
        distance = np.hypot(xx, yy)
        mask = distance <= radius if filled else (distance <= radius) & (distance >= radius - 1.3)
        self._set((xx[mask] + round(x)).astype(int), (yy[mask] + round(y)).astype(int), colour)


def _decades(values):
    values = np.asarray([v for v in values if np.isfinite(v) and v > 0])
    if not len(values):
        return 0.0, 1.0
    lo, hi = math.floor(math.log10(values.min())), math.ceil(math.log10(values.max()))
    return float(lo), float(hi if hi > lo else lo + 1)


def _panel(canvas, left, top, key, title, table, axes):
    settings = [r for r in table if r["axis"] != "reference"]
    costs = np.array([r[COST] for r in settings], float)
    errors = np.array([r[key] for r in settings], float)
    positive = errors[np.isfinite(errors) & (errors > 0)]
    floor = positive.min() / 3 if len(positive) else 1e-6
    shown = np.where(np.isfinite(errors) & (errors <= 0), floor, errors)  # "equal to the reference"
    x_lo, x_hi = _decades(costs)
    y_lo, y_hi = _decades(shown)
    x0, x1 = left + MARGIN_L, left + PANEL_W - MARGIN_R
    y0, y1 = top + PANEL_H - MARGIN_B, top + MARGIN_T

    def px(c):
        return x0 + (math.log10(c) - x_lo) / (x_hi - x_lo) * (x1 - x0)

    def py(e):
        return y0 + (math.log10(e) - y_lo) / (y_hi - y_lo) * (y1 - y0)

    grey = (200, 200, 200)
    for decade in range(int(x_lo), int(x_hi) + 1):
        canvas.line(px(10 ** decade), y0, px(10 ** decade), y1, grey)
        canvas.text(f"1e{decade}", px(10 ** decade) - 10, y0 + 5)
    for decade in range(int(y_lo), int(y_hi) + 1):
        canvas.line(x0, py(10 ** decade), x1, py(10 ** decade), grey)
        canvas.text(f"1e{decade}", left + 6, py(10 ** decade) - 3)
    canvas.line(x0, y0, x1, y0, (0, 0, 0))
    canvas.line(x0, y0, x0, y1, (0, 0, 0))
    canvas.text(title, left + MARGIN_L, top + 6)
    canvas.text("bake cpu time (s)", x0 + (x1 - x0) // 2 - 50, y0 + 17)
    front = pareto_front(costs, shown)
    order = np.argsort(costs)
    front_points = [(px(costs[i]), py(shown[i])) for i in order if front[i]]
    for (a, b), (c, d) in zip(front_points, front_points[1:]):
        canvas.line(a, b, c, d, (0, 0, 0), width=2)
    for i, row in enumerate(settings):
        if not np.isfinite(shown[i]) or not np.isfinite(costs[i]) or costs[i] <= 0:
            continue
        colour = AXIS_COLOURS[axes.index(row["axis"]) % len(AXIS_COLOURS)]
        canvas.disc(px(costs[i]), py(shown[i]), 4.5, colour)
        if front[i]:
            canvas.disc(px(costs[i]), py(shown[i]), 7.5, (0, 0, 0), filled=False)
        canvas.text(_short(row), px(costs[i]) + 9, py(shown[i]) - 3, colour)


def _short(row) -> str:
    value = str(row["value"])
    return {"semi_lagrangian": "sl", "maccormack": "mc", "exponential": "exp",
            "exponential_midpoint": "mid", "adaptive": "adapt"}.get(value, value)[:9]


def plot_study(path, table) -> str:
    """Write the panels to ``path`` (PNG); returns the path."""
    axes = sorted({r["axis"] for r in table if r["axis"] != "reference"}, key=lambda a: (a != "quality", a))
    columns = 3
    rows_count = math.ceil(len(PANELS) / columns)
    legend_h = 16 * (len(table) + 2)
    canvas = Canvas(PANEL_W * columns, PANEL_H * rows_count + legend_h)
    for n, (key, title) in enumerate(PANELS):
        _panel(canvas, (n % columns) * PANEL_W, (n // columns) * PANEL_H, key, title, table, axes)
    y = PANEL_H * rows_count + 6
    canvas.text("circled: pareto front (no setting is both faster and more accurate), joined by the line. "
                "errors against the reference bake.", 10, y)
    for row in table:
        if row["axis"] == "reference":
            continue
        y += 16
        colour = AXIS_COLOURS[axes.index(row["axis"]) % len(AXIS_COLOURS)]
        canvas.disc(16, y + 3, 4.5, colour)
        canvas.text(f"{row['name']}: {row['cpu_s']:.3g} s cpu, {row['wall_s']:.3g} s wall", 28, y)
    write_png(path, canvas.image)
    return str(path)
