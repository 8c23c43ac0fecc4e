"""The rule that picks the novice's optimiser settings from a grid of converged fits (issue 33).

Every setting of the grid (a learning rate and batch size, say) is fitted to convergence on the same
datasets (D_BC and a final D of each method, on seeds outside protocol.seeds); its converged validation
loss on each dataset is compared with the best any setting reached there. The rule:

- **within**: among the settings whose loss is within `tolerance` (2 %) of the grid's best on every
  dataset, the cheapest (least total wall time over the datasets);
- **minimax**: where no setting is within it everywhere, the setting with the smallest worst ratio
  (its loss / the dataset's best) over the datasets.

Ties go to the cheaper setting, then to the one listed first. Pure: numbers in, a Choice out
(benchmarks/bench_fit_grid.py feeds it; tests/test_novice.py reproduces it on a hand-made grid).
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping
from dataclasses import dataclass

from hgd.errors import DataError

TOLERANCE = 0.02  # a setting "reaches" a dataset's best when its loss is at most 2 % above it


@dataclass(frozen=True)
class Choice:
    setting: Hashable
    branch: str  # "within" (some setting is within tolerance everywhere) or "minimax" (none is)
    worst_ratio: float  # the chosen setting's largest loss / best over the datasets
    cost: float  # its total wall time over the datasets
    within: tuple[Hashable, ...]  # every setting within tolerance on every dataset, in grid order


def loss_ratios(losses: Mapping[Hashable, Mapping[str, float]]) -> dict[Hashable, dict[str, float]]:
    """Each setting's loss on each dataset over the best loss any setting reached there. DataError
    unless every setting has a positive finite loss on the same datasets."""
    if not losses:
        raise DataError("the grid is empty: no setting to choose from")
    datasets = set(next(iter(losses.values())))
    if not datasets:
        raise DataError("the grid's settings were fitted on no dataset")
    for setting, per_dataset in losses.items():
        if set(per_dataset) != datasets:
            raise DataError(f"setting {setting!r} was fitted on {sorted(per_dataset)}, not {sorted(datasets)}")
        bad = {d: v for d, v in per_dataset.items() if not (math.isfinite(v) and v > 0)}
        if bad:
            raise DataError(f"setting {setting!r}: losses must be positive and finite, got {bad}")
    best = {d: min(per_dataset[d] for per_dataset in losses.values()) for d in datasets}
    return {s: {d: per_dataset[d] / best[d] for d in sorted(datasets)} for s, per_dataset in losses.items()}


def choose_setting(losses: Mapping[Hashable, Mapping[str, float]], costs: Mapping[Hashable, float],
                   tolerance: float = TOLERANCE) -> Choice:
    """The rule above: `losses[setting][dataset]` the converged validation loss, `costs[setting]` the
    setting's total wall time over the datasets."""
    ratios = loss_ratios(losses)
    if set(costs) != set(losses):
        raise DataError(f"costs name settings {sorted(map(repr, costs))}, the losses {sorted(map(repr, losses))}")
    if not 0 <= tolerance < math.inf:
        raise DataError(f"tolerance must be a non-negative number, got {tolerance!r}")
    order = list(losses)
    worst = {s: max(ratios[s].values()) for s in order}
    within = tuple(s for s in order if worst[s] <= 1 + tolerance)
    if within:
        setting = min(within, key=lambda s: (costs[s], order.index(s)))
        branch = "within"
    else:
        setting = min(order, key=lambda s: (worst[s], costs[s], order.index(s)))
        branch = "minimax"
    return Choice(setting, branch, worst[setting], float(costs[setting]), within)
