"""Settings of the evaluation (paper Section IV).

EvalConfig is made of sections, one per part of the evaluation (the keys eval.<section>.<field>): final
(the final novices' drives), start_set (the paper's set S and its starts' recovery check), safety (Table
I), map (the risk maps, Fig. 7), classification (against threshold, Fig. 8), steering (the Bhattacharyya
histograms), fallback (the test-time fallback) and margins (the claims' equivalence margins); what the
test drives share (layout_seed, starts, curve_starts, drive_s) and tau_multiple stay at its top. Each
section checks its own ranges and joint limits, naming the full key (eval.safety.samples).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from hgd.errors import ConfigError
from hgd.validate import SEED_MAX, Range, check_number, check_ranges, number
from hgd.world.config import LANES, WorldConfig

# A risk map's pixels (each a doubt, an occupancy and an interpolation flag, the doubt interpolated
# over the fan): at most 10 million, ~0.2 GB, on the widest road the world allows (env.lane_width's
# bound: 20 m from the median to each edge); the paper's maps are 180 x 36 pixels on our 3 m lanes
MAX_MAP_PIXELS = 10_000_000
MAX_HALF_WIDTH = LANES * next(f for f in fields(WorldConfig) if f.name == "lane_width").metadata["range"].high / 2


def _choice(key: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ConfigError(f"{key} must be one of {', '.join(allowed)}, got {value!r}")


@dataclass(frozen=True)
class FinalConfig:
    """eval.final: the final novices' drives. The table's and the verdicts' N starts, each on its own fixed
    layout of eval.layout_seed, the same for every method, training seed and the expert
    (hgd.evaluation.episodes; issue 21: five starts misstate the rates 2-3x); and the paper's drive
    (Table II), kept as its own paper-comparable row: layouts fixed layouts of eval.layout_seed + 1, totals
    over the first samples samples; also the drives of the Bhattacharyya comparison (the paper's is on
    them) and of the fallback."""

    starts: int = number(100, 1, 10_000)  # [1, 10,000] test drives of each final novice
    layouts: int = number(5, 1, 10_000)  # [1, 10,000], and <= samples
    samples: int = number(5000, 1, 10_000_000)  # [1, 10 million] steps in all, per novice

    def __post_init__(self) -> None:
        check_ranges(self, "eval.final")
        if self.samples < self.layouts:
            raise ConfigError(f"eval.final.samples {self.samples} must be at least eval.final.layouts "
                              f"{self.layouts} (one step per layout)")


@dataclass(frozen=True)
class StartSetConfig:
    """eval.start_set: the paper's set S of conservative initialisations (hgd.evaluation.starts), where
    random starts are drawn (the test drives' and, with protocol.starts = random, the training rollouts')
    and the safety evaluation samples, and the recovery check a random start must pass."""

    # |y| bound of S (m), (0, 20], and with the car's body on the road (hgd.evaluation.starts.check_start_set);
    # None: from the road's geometry, the car on the road: env.lane_width - env.ego_width / 2 (2.25 m on our
    # 6 m road; the paper's [-6, 6] m is on a 12 m road): hgd.evaluation.starts.y_range
    y_range: float | None = number(None, 0, 20, low_open=True)
    heading_deg: float = number(15.0, 0, 180, low_open=True)  # deg, (0, 180]: |theta| bound of S
    speed_min: float = number(4.0, 0, 100, low_open=True)  # m/s, (0, 100], and <= speed_max
    speed_max: float = number(5.0, 0, 100, low_open=True)  # m/s, (0, 100], and <= env.max_speed
    # m, (0, 100 km]: S requires an obstacle this close ahead (see hgd.evaluation.safety)
    obstacle_distance: float = number(8.0, 0, 100_000, low_open=True)
    # random starts are kept only if pi_H recovers from them within this many seconds (0: all of S);
    # s, [0, 3600]: pi_H drives that long from each start it checks
    check_s: float = number(10.0, 0, 3600)
    # a stall: speed below stall_speed (m/s) for at least stall_time_s seconds (counted like a collision,
    # in the recovery check and in every test drive's events)
    stall_speed: float = number(0.5, 0, 100, low_open=True)  # m/s, (0, 100]: env.max_speed's bound
    stall_time_s: float = number(5.0, 0, 86_400, low_open=True)  # s, (0, one day]: env.time_limit's bound

    def __post_init__(self) -> None:
        check_ranges(self, "eval.start_set")
        if self.speed_min > self.speed_max:
            raise ConfigError("eval.start_set.speed_min must not exceed eval.start_set.speed_max")


@dataclass(frozen=True)
class SafetyConfig:
    """eval.safety: safety inside / outside the estimated permitted set (Table I), from initialisations in S
    drawn by a rejection sampler (hgd.evaluation.safety)."""

    samples: int = number(100, 1, 100_000)  # [1, 100,000] initialisations in each of P-hat and P-hat'
    horizon_s: float = number(20.0, 0, 3600, low_open=True)  # s, (0, 3600]: novice rollout length from each
    # [1, 1 million] candidate states drawn (and held) per batch by the rejection sampler
    batch_size: int = number(4096, 1, 1_000_000)
    # [1, 100,000]: the sampler gives up (reporting a shortfall) after this many batches, each a road
    max_batches: int = number(500, 1, 100_000)
    # [1, 10,000]: each group spans >= this many roads: a batch (one road) adds <= ceil(n / roads)
    roads: int = number(20, 1, 10_000)

    def __post_init__(self) -> None:
        check_ranges(self, "eval.safety")


@dataclass(frozen=True)
class MapConfig:
    """eval.map: the risk maps (Fig. 7; also the classification's, Fig. 8). A map's pixels, at most
    MAX_MAP_PIXELS on the widest road, are (behind + length) x 2 (half width + margin) / resolution**2."""

    length: float = number(40.0, 0, 1000, low_open=True)  # m, (0, 1000] of road ahead of the ego
    behind: float = number(5.0, 0, 1000, low_open=True)  # m, (0, 1000] of road behind the ego
    resolution: float = number(0.25, 0.05, 100)  # m per pixel, [0.05, 100]
    # m, (0, 100] beyond each road edge (occupied space off the road)
    margin: float = number(1.5, 0, 100, low_open=True)
    # [2, 1000] each: a map interpolates its doubt over a 2-D fan of curvatures x points_per_trajectory
    # novice samples (<= 1 million), at least two arcs of two points
    curvatures: int = number(41, 2, 1000)  # constant-curvature trajectories sampled from the ego pose
    points_per_trajectory: int = number(80, 2, 1000)  # [2, 1000] points along each
    unreached: str = "mask"  # pixels outside the fan's reach: "mask" (not classified) | "nearest" sample's doubt
    headings: str = "gate"  # fan sample headings: "gate" = clipped to the gate's max_heading | "arc" = along the arc

    def __post_init__(self) -> None:
        _choice("eval.map.unreached", self.unreached, ("mask", "nearest"))
        _choice("eval.map.headings", self.headings, ("gate", "arc"))
        check_ranges(self, "eval.map")
        widest = 2 * (MAX_HALF_WIDTH + self.margin) / self.resolution
        pixels = round((self.behind + self.length) / self.resolution) * round(widest)
        if pixels > MAX_MAP_PIXELS:
            raise ConfigError(
                f"eval.map.resolution {self.resolution} m over eval.map.behind + eval.map.length "
                f"{self.behind + self.length:g} m and eval.map.margin {self.margin} m is up to {pixels} "
                f"pixels per map (on the widest road, {MAX_HALF_WIDTH} m to each edge): at most {MAX_MAP_PIXELS} are allowed"
            )


@dataclass(frozen=True)
class ClassificationConfig:
    """eval.classification: the risk maps' classification against threshold (Fig. 8). Its thresholds are
    in absolute doubt (the same grid for every seed, not placed around its tau, so tau / optimum is not
    quantised by the grid): log-spaced from threshold_min to threshold_max, thresholds_per_decade to a
    factor 10 (100: neighbours 2.3 % apart, 701 thresholds on a sweep of sorted doubts). The span holds
    the main job's learned taus and optima (5.7e-4 ... 5.4e-3 at commit bc5382b) by more than two decades
    either side; an optimum on its edge is flagged."""

    layouts: int = number(40, 1, 10_000)  # [1, 10,000] maps, one per random layout
    thresholds_per_decade: int = number(100, 1, 10_000)  # [1, 10,000]
    threshold_min: float = number(1e-6, 0, 1_000_000, low_open=True, high_open=True)  # (0, 1e6), below threshold_max
    threshold_max: float = number(10.0, 0, 1_000_000, low_open=True)  # (0, 1e6]

    def __post_init__(self) -> None:
        check_ranges(self, "eval.classification")
        if self.threshold_min >= self.threshold_max:
            raise ConfigError("eval.classification.threshold_min must be below eval.classification.threshold_max")
        count = self.thresholds_per_decade * (math.log10(self.threshold_max) - math.log10(self.threshold_min))
        if count > 100_000:
            raise ConfigError(f"eval.classification.thresholds_per_decade {self.thresholds_per_decade} over "
                              f"[eval.classification.threshold_min, eval.classification.threshold_max] is "
                              f"{count:,.0f} thresholds: at most 100,000 are allowed")


@dataclass(frozen=True)
class SteeringConfig:
    """eval.steering: the histograms of the Bhattacharyya distance of steering distributions."""

    bins: int = number(41, 1, 10_000)  # [1, 10,000] histogram bins
    # rad, (0, pi/2]; histogram support [-range, range] (the world's max_steering)
    range: float = number(0.5, 0, math.pi / 2, low_open=True)

    def __post_init__(self) -> None:
        check_ranges(self, "eval.steering")


@dataclass(frozen=True)
class FallbackConfig:
    """eval.fallback: the test-time fallback (stage fallback, hgd.evaluation.fallback): the final novice
    drives the test episodes; above multiple x tau a fallback takes over, below min(1, multiple) x tau it
    hands back once it has driven hold_s. The headline multiple is 1 (the learned tau itself, the boundary
    of the paper's P-hat); the hold is the human gate's own min_hold (expert.gate.min_hold)."""

    tau_multiple: float = number(1.0, 0, 1000, low_open=True)  # (0, 1000]
    hold_s: float = number(1.0, 0, 3600)  # s, [0, 3600]
    # the fallback curve's multiples (the 0.33 ... 10): 1 to 20 entries, each (0, 1000]
    multiples: tuple[float, ...] = (0.33, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0)

    def __post_init__(self) -> None:
        check_ranges(self, "eval.fallback")
        multiples = self.multiples
        if not isinstance(multiples, (list, tuple)) or not 1 <= len(multiples) <= 20:
            raise ConfigError(f"eval.fallback.multiples must list 1 to 20 entries (each a multiple of tau), got {multiples!r}")
        for value in multiples:
            check_number("eval.fallback.multiples", value, Range(0, 1000, low_open=True))
        object.__setattr__(self, "multiples", tuple(float(v) for v in multiples))


@dataclass(frozen=True)
class MarginsConfig:
    """eval.margins: relative equivalence margins of the claims' paired comparisons (hgd.evaluation.margins,
    one rule fixed before any result): half the smallest relative difference |lower - higher| / higher the
    paper reports between the groups a claim compares (paper_results.json); a comparison's delta is this
    share of this run's mean of the group the claim puts higher. Methods (R1, R4; Table II): collisions /m
    min(1.020e-3 / 1.020e-3, 0.973e-3 / 0.973e-3) / 2; departures /m likewise; Bhattacharyya
    min((0.1057 - 0.0834) / 0.1057, (0.1173 - 0.1057) / 0.1173) / 2. Outside vs inside P-hat (R2; Table I):
    (7.533 - 0.607) / 7.533 / 2, (12.092 - 0.607) / 12.092 / 2, (3.740 - 1.630) / 3.740 / 2."""

    collision_rate: float = number(0.5, 0, 1, low_open=True)  # (0, 1]: share of the higher group's mean
    departure_rate: float = number(0.5, 0, 1, low_open=True)  # (0, 1]
    bhattacharyya: float = number(0.04944586530264279, 0, 1, low_open=True)  # (0, 1]
    safety_collision_rate: float = number(0.4597106066640117, 0, 1, low_open=True)  # (0, 1]
    safety_departure_rate: float = number(0.474900760833609, 0, 1, low_open=True)  # (0, 1]
    safety_departure_duration_s: float = number(0.2820855614973262, 0, 1, low_open=True)  # (0, 1]

    def __post_init__(self) -> None:
        check_ranges(self, "eval.margins")


#: EvalConfig's sections: field name -> its dataclass
SECTIONS: dict[str, type] = {"final": FinalConfig, "start_set": StartSetConfig, "safety": SafetyConfig, "map": MapConfig,
                             "classification": ClassificationConfig, "steering": SteeringConfig,
                             "fallback": FallbackConfig, "margins": MarginsConfig}


@dataclass(frozen=True)
class EvalConfig:
    # Every number has a range (checked in __post_init__, hgd.validate; a bool is not a number).
    # Counts are bounded where they drive time or memory, far above the paper's values.
    # The test drives: the learning curves and the final novices' table (and the verdicts) drive starts on
    # fixed layouts of layout_seed (eval.final); the curves' starts are the first curve_starts of the table's.
    # [0, 2**31 - 1]; fixed layouts, shared by every policy and training seed
    layout_seed: int = number(20190520, 0, SEED_MAX)
    # where test drives start: "random" = one initialisation in S per layout (hgd.evaluation.driving
    # .random_start, fixed by the layout's road seed; eval.start_set), "nominal" = the lane centre at ego_start_x
    starts: str = "random"
    curve_starts: int = number(40, 1, 10_000)  # [1, 10,000]: one test drive per start, epoch and policy
    # s, (0, 3600]: each of those drives is capped at this long. Rule: long enough to pass several
    # obstacles at the nominal speed: 30 s at env.initial_speed 4.5 m/s is 135 m, 4-5 obstacles at
    # 30 m spacing (a start lies before the second). Cost: 300 steps a drive, so 30,000 steps per
    # final novice and at most 40 x 300 x (K + 1) = 72,000 per method's curve (K = 5), against ~2,200 a
    # drive to the road's end: measured, one evaluate stage's drives and starts take ~9 s (before: ~16 s
    # for 8 full-road curve drives), a third of it drawing the 105 starts' recovery checks
    drive_s: float = number(30.0, 0, 3600, low_open=True)
    # (0, 1e6]; scales tau for the safety evaluation and the maps
    tau_multiple: float = number(1.0, 0, 1_000_000, low_open=True)
    final: FinalConfig = field(default_factory=FinalConfig)
    start_set: StartSetConfig = field(default_factory=StartSetConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    map: MapConfig = field(default_factory=MapConfig)
    classification: ClassificationConfig = field(default_factory=ClassificationConfig)
    steering: SteeringConfig = field(default_factory=SteeringConfig)
    fallback: FallbackConfig = field(default_factory=FallbackConfig)
    margins: MarginsConfig = field(default_factory=MarginsConfig)

    def __post_init__(self) -> None:
        _choice("eval.starts", self.starts, ("random", "nominal"))
        check_ranges(self, "eval")
        for name, kind in SECTIONS.items():
            if not isinstance(getattr(self, name), kind):
                raise ConfigError(f"eval.{name} must be a {kind.__name__}, got {type(getattr(self, name)).__name__}")


def equivalence_margins(ev: EvalConfig | None = None) -> dict[str, float]:
    """The claims' relative equivalence margins (hgd.evaluation.claims.claims' ``margins``; δ is this share
    of the higher group's mean, hgd.evaluation.margins), from ``ev`` (the defaults without one):
    ``{"collision_rate", "departure_rate", "bhattacharyya"}`` for the methods' comparisons and
    ``"safety.<quantity>"`` for outside vs inside P̂ (eval.margins)."""
    margins = (ev or EvalConfig()).margins
    return {f.name.replace("safety_", "safety.", 1): float(getattr(margins, f.name)) for f in fields(margins)}


def paper_results() -> dict:
    """The paper's numbers (Tables I-II, Fig. 8), kept as data in paper_results.json."""
    import json
    from importlib.resources import files

    return json.loads(files("hgd.evaluation").joinpath("paper_results.json").read_text())
