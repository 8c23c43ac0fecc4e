"""Risk maps (paper Fig. 7) and free/occupied classification against the doubt threshold (Fig. 8).

"Individual pixels were assigned to P̂ or P̂' by sampling novice doubt along constant
curvature trajectories and then performing linear interpolation" (paper Sec. IV-D).
A pixel is predicted free (in P̂) when its interpolated doubt is <= the threshold; it is
truly occupied when its centre is off the road or inside an obstacle car. Samples carry
headings the car can have (eval.map.headings=gate: clipped to the gate's max_heading), and
pixels the fan of arcs does not reach are masked, i.e. not classified (eval.map.unreached=mask).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import LinearNDInterpolator, NearestNDInterpolator
from scipy.spatial import Delaunay

from hgd.errors import ConfigError, DataError
from hgd.evaluation.config import EvalConfig
from hgd.evaluation.driving import road
from hgd.evaluation.metrics import SCORE_NAMES, optimum, threshold_sweep
from hgd.world.config import LANES, WorldConfig
from hgd.world.layout import Layout
from hgd.world.observation import observe

Progress = Callable[[int], None]
Pose = tuple[float, float, float, float]


@dataclass(frozen=True)
class RiskMap:
    """Interpolated doubt over a pixel grid around an ego pose.

    xs (W,), ys (H,): pixel-centre coordinates (m), increasing; doubt (H, W): the novice's
    interpolated doubt at pixel (row i, column j) = (ys[i], xs[j]); occupied (H, W): the pixel
    centre is off the road or inside an obstacle; layout; ego_pose (x, y, theta, speed);
    samples (N, 4): the states the doubt was sampled at, sample_doubts (N,) their doubt;
    resolution: the pixel size (m); interpolated (H, W): the pixel lies in the samples' convex
    hull and got a linearly interpolated doubt; elsewhere doubt is NaN (masked: not classified)
    or, with eval.map.unreached=nearest, the nearest sample's (None when not recorded).
    """

    xs: np.ndarray
    ys: np.ndarray
    doubt: np.ndarray
    occupied: np.ndarray
    layout: Layout
    ego_pose: Pose
    samples: np.ndarray
    sample_doubts: np.ndarray
    resolution: float
    interpolated: np.ndarray | None = None

    def free(self, threshold: float) -> np.ndarray:
        """(H, W) bools: the pixel is in P̂ (doubt <= threshold), predicted free (False where masked)."""
        return self.doubt <= threshold

    @property
    def classified(self) -> np.ndarray:
        """(H, W) bools: the pixel has a doubt (is not masked)."""
        return np.isfinite(self.doubt)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(left, right, bottom, top) of the pixel grid in metres (matplotlib's imshow extent)."""
        h = self.resolution / 2
        return (float(self.xs[0] - h), float(self.xs[-1] + h), float(self.ys[0] - h), float(self.ys[-1] + h))


def pixel_grid(world: WorldConfig, x0: float, config: EvalConfig) -> tuple[np.ndarray, np.ndarray]:
    """Pixel centres: xs over [x0 - map.behind, x0 + map.length], ys over
    ±(half_width + map.margin), at map.resolution (a span that is not a whole number of pixels
    is rounded to the nearest number of pixels, starting from the low edge)."""
    res = config.map.resolution
    lo_x, lo_y = x0 - config.map.behind, -(world.half_width + config.map.margin)
    n_x = max(1, round((config.map.behind + config.map.length) / res))
    n_y = max(1, round(2 * (world.half_width + config.map.margin) / res))
    return lo_x + (np.arange(n_x) + 0.5) * res, lo_y + (np.arange(n_y) + 0.5) * res


def occupancy(world: WorldConfig, layout: Layout, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """(len(ys), len(xs)) bools: pixel centre off the road (|y| > half_width, the env's
    departure test) or inside an obstacle's box (closed: on its edge counts as inside)."""
    xs, ys = np.asarray(xs, dtype=np.float64), np.asarray(ys, dtype=np.float64)
    occupied = np.repeat((np.abs(ys) > world.half_width)[:, None], xs.size, axis=1)
    hl, hw = world.obstacle_length / 2, world.obstacle_width / 2
    centre, radius = (xs[0] + xs[-1]) / 2, (xs[-1] - xs[0]) / 2 + hl
    for i in layout.indices_near(centre, radius):
        in_x = np.abs(xs - layout.xs[i]) <= hl
        in_y = np.abs(ys - layout.ys[i]) <= hw
        occupied |= in_y[:, None] & in_x[None, :]
    return occupied


def fan_curvatures(world: WorldConfig, ego_y: float, config: EvalConfig) -> tuple[np.ndarray, np.ndarray]:
    """(curvatures, arc lengths) of the map.curvatures constant-curvature arcs from the ego.

    In the ego's frame (forward u, left v) the arcs end on the boundary of the rectangle
    [0, L] x [-D, D], L = map.length and D = half_width + map.margin + |ego_y| (the lateral
    distance from the ego to the farther map edge, so the rectangle covers the map's width
    on both sides). Arc i ends at the boundary point seen from the ego at chord angle
    alpha_i, uniform in [-pi/4, pi/4]; an arc whose chord angle is alpha turns by 2 alpha,
    so no arc turns more than 90 degrees. An end point on the far edge (L, L tan alpha) gives
    curvature sin(2 alpha) / L, one on a side edge (D / tan|alpha|, ±D) gives
    ±2 sin^2(alpha) / D; the arc length is 2 alpha / curvature (L for the straight arc).
    So the curvatures are symmetric in [-k_max, k_max] with k_max = 1 / D (a quarter circle
    of radius D reaches the farther edge), dense near 0 where small changes of curvature
    sweep far across the distant road, and arc lengths are at most ~L.
    """
    n, length = int(config.map.curvatures), float(config.map.length)
    depth = world.half_width + config.map.margin + abs(float(ego_y))
    alpha = np.linspace(-math.pi / 4, math.pi / 4, n)
    on_far_edge = np.abs(np.tan(alpha)) * length <= depth
    kappa = np.where(on_far_edge, np.sin(2 * alpha) / length, 2 * np.sign(alpha) * np.sin(alpha) ** 2 / depth)
    arc = np.full(n, length)
    curved = kappa != 0
    arc[curved] = 2 * alpha[curved] / kappa[curved]
    return kappa, arc


def fan_states(world: WorldConfig, ego_pose: Sequence[float], config: EvalConfig, max_heading: float | None = None
               ) -> np.ndarray:
    """(1 + map.curvatures * map.points_per_trajectory, 4) states: the ego pose, then for
    each arc of `fan_curvatures` the points at arc lengths s_j = arc * j / P, j = 1..P
    (P = map.points_per_trajectory), each (x, y, heading along the arc, ego speed); every
    heading clipped to [-max_heading, max_heading] when max_heading is given."""
    x0, y0, theta0, speed = (float(v) for v in ego_pose)
    kappa, arc = fan_curvatures(world, y0, config)
    p = int(config.map.points_per_trajectory)
    s = arc[:, None] * (np.arange(1, p + 1) / p)[None, :]
    turn = kappa[:, None] * s
    # sin(ks)/k and (1 - cos(ks))/k with their straight-line limits s and 0
    u = s * np.sinc(turn / math.pi)
    v = np.divide(1 - np.cos(turn), kappa[:, None], out=np.zeros_like(s), where=kappa[:, None] != 0)
    c, sn = math.cos(theta0), math.sin(theta0)
    fan = np.column_stack([
        (x0 + u * c - v * sn).ravel(), (y0 + u * sn + v * c).ravel(), (theta0 + turn).ravel(), np.full(s.size, speed),
    ])
    states = np.vstack([[x0, y0, theta0, speed], fan])
    if max_heading is not None:
        states[:, 2] = np.clip(states[:, 2], -float(max_heading), float(max_heading))
    return states


def risk_map(
    novice: object, world: WorldConfig, layout: Layout, ego_pose: Sequence[float], config: EvalConfig | None = None,
    max_heading: float | None = None,
) -> RiskMap:
    """The risk map of `novice` around `ego_pose` = (x, y, theta, speed) on `layout`.

    Doubt is sampled at the `fan_states` (one batched novice.doubt(observe(states, layout))
    call), i.e. at each point the car would occupy, heading along its arc, if it drove that
    constant-curvature arc at its current speed; with config.map.headings == "gate" and
    `max_heading` given (the gate's heading limit, rad) headings are clipped to it, the
    headings the car can have. Each pixel centre gets the linear
    interpolation (scipy LinearNDInterpolator, on a Delaunay triangulation of the sample
    positions made with Qhull's deterministic joggle "QJ") of the sample doubts; pixels
    outside the samples' convex hull (behind the ego, and beside it wider than 45 degrees
    from its heading, which no forward arc reaches) are marked False in `interpolated` and
    get doubt NaN (config.map.unreached == "mask": not classified), or the doubt of the
    nearest sample ("nearest", NearestNDInterpolator). See `pixel_grid` and `occupancy` for
    the grid and the truth.
    """
    config = config or EvalConfig()
    pose = tuple(float(v) for v in ego_pose)
    if len(pose) != 4 or not all(math.isfinite(v) for v in pose):
        raise DataError(f"ego_pose must be four finite numbers (x, y, theta, speed), got {ego_pose!r}")
    states = fan_states(world, pose, config, max_heading if config.map.headings == "gate" else None)
    doubts = np.asarray(novice.doubt(observe(states, layout)), dtype=np.float64).reshape(-1)
    if doubts.shape[0] != states.shape[0] or not np.all(np.isfinite(doubts)):
        raise DataError("novice.doubt must return one finite doubt per observation")
    xs, ys = pixel_grid(world, pose[0], config)
    gx, gy = np.meshgrid(xs, ys)
    # Coordinates relative to the ego: the fan's triangulation then does not depend on where
    # on the road it lies.
    points = states[:, :2] - states[0, :2]
    pixels = np.column_stack([gx.ravel() - pose[0], gy.ravel() - pose[1]])
    # Each arc's points lie on one circle (the straight one on a line), so a plain Delaunay
    # triangulation has many nearly flat triangles, on which LinearNDInterpolator's point
    # location gives up its walk and searches every triangle (0.2-3 s per map, measured).
    # Qhull's joggle (QJ, fixed seed: deterministic) avoids them (~5 ms per map); the
    # interpolation itself uses the exact points.
    tri = Delaunay(points, qhull_options="QJ")
    doubt = LinearNDInterpolator(tri, doubts)(pixels)
    interpolated = ~np.isnan(doubt)
    if not interpolated.all() and config.map.unreached == "nearest":
        doubt[~interpolated] = NearestNDInterpolator(points, doubts)(pixels[~interpolated])
    doubt, interpolated = doubt.reshape(gx.shape), interpolated.reshape(gx.shape)
    return RiskMap(xs=xs, ys=ys, doubt=doubt, occupied=occupancy(world, layout, xs, ys), interpolated=interpolated,
                   layout=layout, ego_pose=pose, samples=states, sample_doubts=doubts,
                   resolution=float(config.map.resolution))


def random_ego_pose(world: WorldConfig, layout: Layout, config: EvalConfig, rng: np.random.Generator) -> Pose:
    """A pose for a map: a lane centre at random, x uniform in [ego_start_x, road_length -
    map.length] (a full map of road ahead), heading 0, speed world.initial_speed (4.5 m/s by
    default, the expert's nominal speed); redrawn (up to 1000 times) while the ego's box
    overlaps an obstacle."""
    hi = world.road_length - config.map.length
    if hi < world.ego_start_x:
        raise ConfigError(f"road_length {world.road_length} leaves no room for a map of {config.map.length} m")
    for _ in range(1000):
        y = world.lane_center(int(rng.integers(LANES)))
        x = float(rng.uniform(world.ego_start_x, hi))
        if layout.overlapping(x, y, 0.0) < 0:
            return (x, y, 0.0, world.initial_speed)
    raise DataError("no obstacle-free ego pose found in 1000 draws")


def threshold_grid(low: float, high: float, per_decade: int) -> np.ndarray:
    """Thresholds log-spaced in absolute doubt from ``low`` to ``high``, both included, ``per_decade`` to a
    factor 10 (eval.classification.threshold_min, .threshold_max, .thresholds_per_decade): fixed for every seed, not
    placed relative to its tau, so tau / optimum is not quantised to the grid's steps around tau."""
    if isinstance(per_decade, bool) or int(per_decade) != per_decade or per_decade < 1:
        raise ConfigError(f"thresholds per decade must be a positive integer, got {per_decade!r}")
    if not 0 < low < high or not math.isfinite(high):
        raise ConfigError(f"threshold grid needs 0 < low < high, got low={low!r}, high={high!r}")
    return np.geomspace(low, high, int(round(per_decade * (math.log10(high) - math.log10(low)))) + 1)


def map_poses(world: WorldConfig, n_layouts: int, seed: int, config: EvalConfig) -> list[tuple[Layout, Pose]]:
    """The (layout, ego pose) of each classification map: map i draws with
    rng = default_rng(SeedSequence([seed, i])) a road seed uniform in [0, 2**31) (its road,
    see driving.road), then a `random_ego_pose`."""
    if isinstance(n_layouts, bool) or int(n_layouts) != n_layouts or n_layouts < 1:
        raise ConfigError(f"n_layouts must be a positive integer, got {n_layouts!r}")
    out = []
    for i in range(int(n_layouts)):
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), i]))
        layout = road(world, int(rng.integers(2**31)))
        out.append((layout, random_ego_pose(world, layout, config, rng)))
    return out


#: The scores whose optimum over the thresholds classification_sweep reports.
OPTIMISED = ("micro_f1", "balanced_accuracy", "macro_f1")


def classification_sweep(
    novice: object,
    world: WorldConfig,
    n_layouts: int,
    seed: int,
    thresholds: Sequence[float] | np.ndarray,
    config: EvalConfig | None = None,
    progress: Progress | None = None,
    *,
    tau: float | None = None,
    max_heading: float | None = None,
) -> dict:
    """Fig. 8: pixelwise free/occupied classification of the risk maps of `n_layouts` random
    roads (`map_poses`, `risk_map` with `max_heading`), pooled over all their classified
    (unmasked) pixels, at each threshold (metrics.threshold_sweep: occupied is the positive
    class, predicted occupied when doubt > threshold).

    Returns plain lists/floats: thresholds and the scores of metrics.SCORE_NAMES (micro_f1,
    macro_f1, balanced_accuracy, free_f1, occupied_f1), one per threshold; for each score s of
    OPTIMISED, optima[s] = {threshold, score, at_edge} (metrics.optimum: the first best
    threshold; at_edge when it is the grid's first or last) and best_threshold_<s> (the same
    threshold; best_threshold alone is micro_f1's); on_edge (any optimum at an edge) and
    warnings (a sentence per such optimum); with `tau`, at_tau = every score at exactly tau;
    n_layouts, pixels (classified), occupied_pixels (of those), masked_pixels. progress(k)
    after each map.
    """
    config = config or EvalConfig()
    doubts, occupied = [], []
    for k, (layout, pose) in enumerate(map_poses(world, n_layouts, seed, config), 1):
        m = risk_map(novice, world, layout, pose, config, max_heading=max_heading)
        doubts.append(m.doubt.ravel())
        occupied.append(m.occupied.ravel())
        if progress is not None:
            progress(k)
    doubt, occ = np.concatenate(doubts), np.concatenate(occupied)
    classified = np.isfinite(doubt)
    if not classified.any():
        raise DataError("no pixel of the classification maps is reached by the fan of arcs")
    doubt, occ, masked = doubt[classified], occ[classified], int((~classified).sum())
    sweep = threshold_sweep(doubt, occ, thresholds)
    out: dict = {"thresholds": [float(t) for t in sweep["thresholds"]]}
    out.update({name: [float(v) for v in sweep[name]] for name in SCORE_NAMES})
    out["optima"] = {name: optimum(sweep["thresholds"], sweep, key=name) for name in OPTIMISED}
    out.update({f"best_threshold_{name}": o["threshold"] for name, o in out["optima"].items()})
    out["best_threshold"] = out["optima"]["micro_f1"]["threshold"]
    edge = [name for name, o in out["optima"].items() if o["at_edge"]]
    out["on_edge"] = bool(edge)
    out["warnings"] = [f"the best {name} threshold {out['optima'][name]['threshold']:.4g} lies on the edge of the "
                       f"grid [{out['thresholds'][0]:.4g}, {out['thresholds'][-1]:.4g}]: widen it" for name in edge]
    if tau is not None:
        at_tau = threshold_sweep(doubt, occ, [float(tau)])
        out["at_tau"] = {name: float(at_tau[name][0]) for name in SCORE_NAMES}
    out.update(n_layouts=int(n_layouts), pixels=int(occ.size), occupied_pixels=int(occ.sum()), masked_pixels=masked)
    return out
