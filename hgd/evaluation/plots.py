"""The paper's figures as matplotlib Figures (Figs. 3-4, 6, 7, 8 and Table I as bars).

Every function builds a `matplotlib.figure.Figure` directly (no pyplot, no global state,
safe under the Agg backend) and returns it; the caller saves it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle

from hgd.algorithms.methods import method as get_method
from hgd.algorithms.records import Records
from hgd.errors import DataError
from hgd.evaluation.driving import road, split_drives
from hgd.evaluation.metrics import SCORE_NAMES
from hgd.evaluation.riskmap import OPTIMISED, RiskMap
from hgd.world.config import WorldConfig
from hgd.world.layout import Layout

#: Legend names of the classification scores (paper Fig. 8).
SCORE_LABELS: dict[str, str] = {
    "micro_f1": "Micro-average F1",
    "macro_f1": "Average F1",
    "balanced_accuracy": "Balanced accuracy",
    "free_f1": "Free-space F1",
    "occupied_f1": "Occupied-space F1",
}

SAFE_COLOUR, UNSAFE_COLOUR, EGO_COLOUR, MASKED_COLOUR = "#2b6cb0", "#c53030", "purple", "0.85"
EXPERT_COLOUR = "0.6"  # the expert's reference path in the test-drive figure
CURVE_OFFSET = 0.015  # learning curves: each method's points shifted by this fraction of the label axis's span


def method_style(method: str) -> tuple[str, str, str]:
    """A method's legend name, colour and marker: its registry entry's (hgd.algorithms.methods)."""
    entry = get_method(method)
    return entry.display, entry.style.colour, entry.style.marker



def _column(points: Sequence[Mapping[str, float]], key: str) -> np.ndarray:
    return np.array([float(p.get(key, math.nan)) for p in points], dtype=np.float64)


def learning_curves_figure(
    curves: Mapping[str, Sequence[Mapping[str, float]]], paper: Mapping[str, Sequence[Mapping[str, float]]] | None = None,
    error: str = "se",
) -> Figure:
    """Figs. 3-4: road-departure rate (left) and collision rate (right), per metre, against the
    number of expert labels each novice was trained on; one line per method with error bars, the
    points' `<rate>_<error>` values: "se" (a standard error, as evaluation points carry) or "ci95"
    (a 95 % interval's half-width, as results.json's curves over seeds carry). curves[method] is a
    list of points {labels, collision_rate, departure_rate, collision_rate_<error>,
    departure_rate_<error>}; `paper`, in the same form (error bars optional), is drawn
    dashed without markers for comparison. The methods' points are offset along the label axis
    by CURVE_OFFSET of its span per method (centred), so that none hides another where they
    coincide (N_1 is every method's)."""
    fig = Figure(figsize=(11, 4), layout="constrained")
    axes = fig.subplots(1, 2)
    labels = np.concatenate([_column(points, "labels") for points in curves.values()] or [np.zeros(1)])
    step = CURVE_OFFSET * float(np.nanmax(labels) - np.nanmin(labels)) if np.isfinite(labels).any() else 0.0
    panels = (("departure_rate", "Mean road departure rate (1/m)", "Road departures"),
              ("collision_rate", "Mean collision rate (1/m)", "Collisions"))
    for ax, (key, ylabel, title) in zip(axes, panels):
        for i, (method, points) in enumerate(curves.items()):
            name, colour, marker = method_style(method)
            shift = (i - (len(curves) - 1) / 2) * step
            ax.errorbar(_column(points, "labels") + shift, _column(points, key), yerr=_column(points, f"{key}_{error}"),
                        color=colour, marker=marker, capsize=3, label=name)
        for method, points in (paper or {}).items():
            name, colour, _ = method_style(method)
            se = _column(points, f"{key}_{error}")
            ax.errorbar(_column(points, "labels"), _column(points, key), yerr=None if np.all(np.isnan(se)) else se,
                        color=colour, linestyle="--", alpha=0.6, capsize=2, label=f"{name} (paper)")
        ax.set_xlabel("Expert labels")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{title} per metre over training")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize="small")
    return fig


def _draw_road(ax, layout: Layout, x_range: tuple[float, float], obstacle_colour: str, edge: str = "black",
               alpha: float = 1.0) -> None:
    """Road edges (solid), the lane line (dashed) and the obstacles with centres in x_range."""
    w = layout.config
    lo, hi = x_range
    for y in (-w.half_width, w.half_width):
        ax.plot([lo, hi], [y, y], color="black", linewidth=1.2)
    ax.plot([lo, hi], [0, 0], color="0.5", linewidth=0.8, linestyle="--")
    for x, y in zip(layout.xs, layout.ys):
        if lo - w.obstacle_length <= x <= hi + w.obstacle_length:
            ax.add_patch(Rectangle((x - w.obstacle_length / 2, y - w.obstacle_width / 2), w.obstacle_length,
                                   w.obstacle_width, facecolor=obstacle_colour, edgecolor=edge, linewidth=0.6,
                                   alpha=alpha))


def _departure_starts(drive: Records) -> np.ndarray:
    """The first step of each off-road run of one drive (hgd.evaluation.driving.events)."""
    off = drive.off_road | drive.departure_start
    return off & ~np.concatenate(([False], off[:-1]))


def trajectories_figure(drives_by_method: Mapping[str, Records], world: WorldConfig, expert: Records | None = None,
                        expert_name: str = "expert", layouts: int | None = None) -> Figure:
    """Fig. 6: for each test layout, one panel per method (rows) with the road (edges, lane line),
    its obstacles, the method's path (x, y) in its colour and, in grey, `expert`'s path from the
    same start (the reference drives, e.g. the simulated human's, named `expert_name` in the
    legend). Collisions are marked with x and the starts of road departures with o.
    drives_by_method[m] holds a method's test drives (Records, one rollout per layout, its road
    rebuilt from the records' road seed); drive k of every method and of `expert` is taken to be
    on layout k (the evaluation drives the same fixed episodes for every policy): a reference
    drive on another road is refused (DataError). `layouts` draws only the first that many layouts."""
    methods = [(m, split_drives(drives)[:layouts]) for m, drives in drives_by_method.items()]
    reference = (split_drives(expert) if expert is not None else [])[:layouts]
    n = max((len(drives) for _, drives in methods), default=0)
    rows = n * len(methods)
    fig = Figure(figsize=(14, 0.95 * max(rows, 1) + 0.9), layout="constrained")
    axes = np.atleast_1d(fig.subplots(max(rows, 1), 1, squeeze=False)[:, 0])
    if rows == 0:
        axes[0].set_title("no test drives")
        return fig
    for k in range(n):
        drives = [(i, m, ds[k]) for i, (m, ds) in enumerate(methods) if k < len(ds)]
        ref = reference[k] if k < len(reference) else None
        if ref is not None and int(ref.seed[0]) != int(drives[0][2].seed[0]):
            raise DataError(f"the {expert_name}'s drive {k + 1} is on road {int(ref.seed[0])}, the methods' on "
                            f"{int(drives[0][2].seed[0])}: the reference drives are not from the same episodes")
        xs = [d.state[:, 0] for _, _, d in drives] + ([ref.state[:, 0]] if ref is not None else [])
        lo, hi = min(float(x.min()) for x in xs), max(float(x.max()) for x in xs)
        layout = road(world, int(drives[0][2].seed[0]))
        on_layout = {m: d for _, m, d in drives}
        for j, (method, _) in enumerate(methods):
            ax = axes[k * len(methods) + j]
            name, colour, _ = method_style(method)
            _draw_road(ax, layout, (lo, hi), "0.35")
            if ref is not None:
                ax.plot(ref.state[:, 0], ref.state[:, 1], color=EXPERT_COLOUR, linewidth=2.4, alpha=0.8, zorder=1.5)
            d = on_layout.get(method)
            if d is None:
                ax.text(0.5, 0.5, "no drive on this layout", transform=ax.transAxes, ha="center", va="center")
            else:
                ax.plot(d.state[:, 0], d.state[:, 1], color=colour, linewidth=1.2)
                hits, deps = d.collision_start, _departure_starts(d)
                ax.plot(d.state[hits, 0], d.state[hits, 1], "x", color="red", markersize=7)
                ax.plot(d.state[deps, 0], d.state[deps, 1], "o", color="red", markersize=5, fillstyle="none")
            ax.set_xlim(lo, hi)
            ax.set_ylim(-world.half_width - 2.0, world.half_width + 2.0)
            ax.set_ylabel(f"{name}\ny (m)", fontsize="small")
            if j == 0:
                ax.set_title(f"test layout {k + 1}", fontsize="medium", loc="left")
            if j < len(methods) - 1:
                ax.tick_params(labelbottom=False)
    handles = [Line2D([], [], color=method_style(m)[1], linewidth=1.2, label=method_style(m)[0]) for m, _ in methods]
    if reference:
        handles.append(Line2D([], [], color=EXPERT_COLOUR, linewidth=2.4, alpha=0.8, label=f"{expert_name}, same start"))
    handles += [Line2D([], [], linestyle="none", marker="x", color="red", label="collision"),
                Line2D([], [], linestyle="none", marker="o", color="red", fillstyle="none", label="road departure"),
                Patch(facecolor="0.35", edgecolor="black", label="obstacle")]
    fig.legend(handles=handles, loc="outside upper center", ncol=len(handles), fontsize="small")
    axes[-1].set_xlabel("x along the road (m)")
    return fig


def _draw_ego(ax, pose: Sequence[float], length: float, width: float) -> None:
    x, y, theta = (float(v) for v in pose[:3])
    c, s = math.cos(theta), math.sin(theta)
    # Rectangle rotates about its anchor corner: place the rear-right corner of the rotated box
    corner = (x - c * length / 2 + s * width / 2, y - s * length / 2 - c * width / 2)
    ax.add_patch(Rectangle(corner, length, width, angle=math.degrees(theta), facecolor=EGO_COLOUR,
                           edgecolor="black", linewidth=0.8, zorder=3))


def risk_maps_figure(maps: Sequence[tuple[str, RiskMap, float]]) -> Figure:
    """Fig. 7: side by side, for each (label, map, threshold), the pixels of the map in P̂
    (doubt <= threshold, safe) in blue and in P̂' in red, masked pixels (the fan of arcs does
    not reach them: not classified) in light grey; the ego as a purple box, obstacles as white
    boxes, road edges as black lines, with a legend below the panels saying so. Panels are titled
    "label (threshold)"."""
    n = max(1, len(maps))
    fig = Figure(figsize=(4.2 * n, 3.2), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, n, squeeze=False)[0])
    cmap = ListedColormap([SAFE_COLOUR, UNSAFE_COLOUR]).with_extremes(bad=MASKED_COLOUR)
    for ax, (label, m, threshold) in zip(axes, maps):
        w = m.layout.config
        unsafe = np.ma.masked_array((~m.free(threshold)).astype(float), mask=~m.classified)
        ax.imshow(unsafe, origin="lower", extent=m.extent, cmap=cmap, vmin=0, vmax=1,
                  interpolation="nearest", aspect="auto")
        left, right, bottom, top = m.extent
        _draw_road(ax, m.layout, (left, right), "white")
        _draw_ego(ax, m.ego_pose, w.ego_length, w.ego_width)
        ax.set_xlim(left, right)
        ax.set_ylim(bottom, top)
        ax.set_title(f"{label} (threshold {threshold:.3g})")
        ax.set_xlabel("x along the road (m)")
    axes[0].set_ylabel("y (m)")
    handles = [Patch(facecolor=EGO_COLOUR, edgecolor="black", label="ego car"),
               Patch(facecolor="white", edgecolor="black", label="obstacle"),
               Line2D([], [], color="black", linewidth=1.2, label="road edge"),
               Patch(facecolor=SAFE_COLOUR, label="P̂: doubt ≤ threshold"),
               Patch(facecolor=UNSAFE_COLOUR, label="P̂′: doubt > threshold"),
               Patch(facecolor=MASKED_COLOUR, edgecolor="0.6", label="unreached by the sampled arcs (not classified)")]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize="small")
    return fig


def classification_figure(sweep: Mapping[str, Sequence[float] | float], tau: float) -> Figure:
    """Fig. 8: the five pixelwise classification scores against the doubt threshold (log axis),
    the learned tau as a dashed black vertical line and the best threshold of each optimised
    score (sweep["optima"], else best_threshold by micro F1) as a star on its curve (hollow when
    it lies on the grid's edge), with a dotted grey line at the micro-F1 best."""
    fig = Figure(figsize=(9.5, 4.2), layout="constrained")
    ax = fig.subplots()
    thresholds = np.asarray(sweep["thresholds"], dtype=np.float64)
    for name in SCORE_NAMES:
        ax.plot(thresholds, np.asarray(sweep[name], dtype=np.float64), marker="o", markersize=2.5,
                label=SCORE_LABELS[name])
    ax.axvline(tau, color="black", linestyle="--", linewidth=1.5, label=f"Learned doubt threshold τ = {tau:.3g}")
    optima = sweep.get("optima") or {"micro_f1": {"threshold": sweep.get("best_threshold"), "at_edge": False}}
    for name in (n for n in OPTIMISED if n in optima):
        best = optima[name]["threshold"]
        if best is None or not math.isfinite(float(best)):
            continue
        best = float(best)
        values = np.asarray(sweep[name], dtype=np.float64)
        if name == "micro_f1":
            ax.axvline(best, color="0.4", linestyle=":", linewidth=1.2)
        edge = " (grid edge)" if optima[name].get("at_edge") else ""
        ax.plot([best], [values[int(np.argmin(np.abs(thresholds - best)))]], "*", color="black", markersize=11,
                fillstyle="none" if edge else "full", label=f"Best threshold ({SCORE_LABELS[name]}) = {best:.3g}{edge}")
    ax.set_xscale("log")
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("Doubt threshold τ (log scale)")
    ax.set_ylabel("Classification performance")
    ax.set_title("Pixelwise free vs. occupied classification")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize="small", loc="center left", bbox_to_anchor=(1.02, 0.5))
    return fig


def safety_figure(safety: Mapping[str, Mapping[str, float]], paper: Mapping[str, Mapping[str, float]] | None = None
                  ) -> Figure:
    """Table I as grouped bars: collision rate (1/m), road-departure rate (1/m) and mean departure
    duration (s) for initialisations inside P̂ and outside (P̂'); with `paper` (same
    {"inside": {...}, "outside": {...}} form) the paper's values are hatched bars beside ours."""
    fig = Figure(figsize=(11, 3.6), layout="constrained")
    axes = fig.subplots(1, 3)
    panels = (("collision_rate", "Collision rate (1/m)"), ("departure_rate", "Road departure rate (1/m)"),
              ("departure_duration_s", "Departure duration (s)"))
    groups = ("inside", "outside")
    names = ("P̂ (doubt ≤ τ)", "P̂' (doubt > τ)")
    positions = np.arange(len(groups))
    width = 0.38 if paper else 0.6
    for ax, (key, label) in zip(axes, panels):
        ours = [float(safety.get(g, {}).get(key, math.nan)) for g in groups]
        offset = -width / 2 if paper else 0.0
        ax.bar(positions + offset, np.nan_to_num(ours), width, color=[SAFE_COLOUR, UNSAFE_COLOUR], label="ours")
        for x, value in zip(positions + offset, ours):
            if math.isnan(value):  # an empty group or no departure: say so rather than draw 0
                ax.text(x, 0, "n/a", ha="center", va="bottom", fontsize="small")
        if paper:
            theirs = [float(paper.get(g, {}).get(key, math.nan)) for g in groups]
            ax.bar(positions + width / 2, np.nan_to_num(theirs), width, color="white",
                   edgecolor=[SAFE_COLOUR, UNSAFE_COLOUR], hatch="//", label="paper")
            ax.legend(fontsize="small")
        ax.set_xticks(positions, names)
        ax.set_ylabel(label)
        ax.set_title(label.split(" (")[0])
    fig.suptitle("Novice initialised inside vs. outside the estimated permitted set")
    return fig


def fallback_figure(curves: Mapping[str, Mapping[str, Sequence[Mapping[str, float]]]]) -> Figure:
    """The test-time fallback against the tau multiple above which it engages: one row per fallback
    ("expert", "brake"), columns collisions per metre, progress and the fallback's share of the time;
    one colour and marker per method, each method's points nudged sideways so none hides another.
    curves[method][fallback] is a list of points {multiple, collision_rate, progress, fallback_share}
    (each a number or a seed summary {"mean", "ci"}), drawn with their 95 % intervals."""
    fallbacks = list(dict.fromkeys(f for by in curves.values() for f in by))
    fig = Figure(figsize=(13, 3.6 * max(len(fallbacks), 1)), layout="constrained")
    axes = np.atleast_2d(fig.subplots(max(len(fallbacks), 1), 3, squeeze=False))
    keys = (("collision_rate", "collisions per metre"), ("progress", "progress (fraction of the road)"),
            ("fallback_share", "fallback's share of the time"))

    def value(p: Mapping, key: str) -> tuple[float, float, float]:
        v = p.get(key)
        if isinstance(v, Mapping):
            mean = math.nan if v.get("mean") is None else float(v["mean"])
            ci = v.get("ci") or (mean, mean)
            return mean, mean - float(ci[0]), float(ci[1]) - mean
        return (math.nan if v is None else float(v)), 0.0, 0.0

    n = len(curves)
    for index, (method, by_fallback) in enumerate(curves.items()):
        name, colour, marker = method_style(method)
        nudge = 1.06 ** (index - (n - 1) / 2)  # a log axis: a constant factor per method
        for row, fallback in enumerate(fallbacks):
            points = by_fallback.get(fallback, ())
            x = _column(points, "multiple") * nudge
            for ax, (key, _) in zip(axes[row], keys):
                mean, lo, hi = np.array([value(p, key) for p in points]).T if points else ([], [], [])
                ax.errorbar(x, mean, yerr=[lo, hi], color=colour, marker=marker, markersize=4, capsize=2,
                            elinewidth=0.8, alpha=0.85, label=name)
    for row, fallback in enumerate(fallbacks):
        for ax, (key, label) in zip(axes[row], keys):
            ax.set_xscale("log")
            ax.set_xlabel("the fallback engages above this multiple of tau")
            ax.set_ylabel(label)
            ax.set_title(f"{fallback} fallback", fontsize=9)
            ax.grid(True, alpha=0.3)
            if key != "collision_rate":
                ax.set_ylim(-0.02, 1.05)
        axes[row][0].legend(fontsize=7)
    return fig
