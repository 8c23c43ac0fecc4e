"""Settings of the evaluation (paper Section IV)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from hgd.errors import ConfigError

#: The settings that are words, and the words each accepts.
CHOICES: dict[str, tuple[str, ...]] = {"starts": ("random", "nominal"), "map_unreached": ("mask", "nearest"),
                                       "map_headings": ("gate", "arc")}


@dataclass(frozen=True)
class EvalConfig:
    # learning curves (Figs. 3-4): every epoch's novice on the same fixed layouts and starts
    curve_layouts: int = 8
    layout_seed: int = 20190520  # fixed layouts, shared by every policy and training seed
    # driving performance (Table II): final novices on fixed layouts, totals over the first samples
    final_layouts: int = 5
    final_samples: int = 5000
    # where test drives start: "random" = one initialisation in S per layout (hgd.evaluation.driving
    # .random_start, fixed by the layout's road seed), "nominal" = the lane centre at ego_start_x
    starts: str = "random"
    # random starts are kept only if pi_H recovers from them within this many seconds (0: all of S)
    start_check_s: float = 10.0
    # a stall: speed below stall_speed (m/s) for at least stall_time_s seconds (counted like a collision)
    stall_speed: float = 0.5
    stall_time_s: float = 5.0
    # safety inside / outside the estimated permitted set (Table I)
    safety_samples: int = 100  # initialisations in each of P-hat and P-hat'
    safety_horizon_s: float = 20.0  # novice rollout length from each initialisation
    safety_y_range: float = 2.25  # |y| bound of S (m); the paper's 6 m road is 12 m wide, ours 6 m
    safety_heading_deg: float = 15.0
    safety_speed_min: float = 4.0
    safety_speed_max: float = 5.0
    safety_obstacle_distance: float = 8.0  # S requires an obstacle this close ahead (see hgd.evaluation.safety)
    tau_multiple: float = 1.0  # scales tau for the safety evaluation and the maps
    safety_batch_size: int = 4096  # candidate states drawn per batch by the rejection sampler
    safety_max_batches: int = 500  # the sampler gives up (reporting a shortfall) after this many batches
    safety_roads: int = 20  # each group spans >= this many roads: a batch (one road) adds <= ceil(n / roads)
    # risk maps (Fig. 7) and classification against threshold (Fig. 8)
    map_length: float = 40.0  # m of road ahead of the ego
    map_behind: float = 5.0  # m of road behind the ego
    map_resolution: float = 0.25  # m per pixel
    map_margin: float = 1.5  # m beyond each road edge (occupied space off the road)
    map_curvatures: int = 41  # constant-curvature trajectories sampled from the ego pose
    map_points_per_trajectory: int = 80
    classification_layouts: int = 40
    thresholds: int = 60  # log-spaced from threshold_min * tau to threshold_max * tau
    threshold_min: float = 0.01
    threshold_max: float = 1000.0
    map_unreached: str = "mask"  # pixels outside the fan's reach: "mask" (not classified) | "nearest" sample's doubt
    map_headings: str = "gate"  # fan sample headings: "gate" = clipped to the gate's max_heading | "arc" = along the arc
    # Bhattacharyya distance of steering distributions
    steering_bins: int = 41
    steering_range: float = 0.5  # rad; histogram support [-range, range] (the world's max_steering)

    def __post_init__(self) -> None:
        for name, allowed in CHOICES.items():
            if getattr(self, name) not in allowed:
                raise ConfigError(f"eval.{name} must be one of {', '.join(allowed)}, got {getattr(self, name)!r}")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in CHOICES:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f"eval.{f.name} must be a finite number, got {value!r}")
            may_be_zero = f.name in ("layout_seed", "start_check_s")
            if value < 0 or (value == 0 and not may_be_zero):
                raise ConfigError(f"eval.{f.name} must be {'non-negative' if may_be_zero else 'positive'}, "
                                  f"got {value!r}")
        if self.threshold_min >= self.threshold_max:
            raise ConfigError("eval.threshold_min must be below eval.threshold_max")
        if self.safety_speed_min > self.safety_speed_max:
            raise ConfigError("eval.safety_speed_min must not exceed eval.safety_speed_max")
        for name in ("safety_batch_size", "safety_max_batches", "safety_roads"):
            if not isinstance(getattr(self, name), int):
                raise ConfigError(f"eval.{name} must be an integer, got {getattr(self, name)!r}")
        for name in ("map_curvatures", "map_points_per_trajectory"):
            # a risk map interpolates over a 2-D fan of samples: at least two arcs of two points
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 2:
                raise ConfigError(f"eval.{name} must be an integer >= 2, got {getattr(self, name)!r}")


def paper_results() -> dict:
    """The paper's numbers (Tables I-II, Fig. 8), kept as data in paper_results.json."""
    import json
    from importlib.resources import files

    return json.loads(files("hgd.evaluation").joinpath("paper_results.json").read_text())
