"""Where the main job's time went: each stage kind's own wall time, read from outputs/timings/*.json
(written by pipeline.runner around a stage's work, after its imports and config loading).

    python benchmarks/job_breakdown.py [--total SECONDS]

Prints per stage kind (train, rollout-<method>, aggregate, evaluate, fallback, risk, ...) the number
of stages, their summed wall time and the summed per-seed time (CPU-side work: seeds run in
parallel workers, so per-seed sums exceed the wall); with --total (the measured wall of the whole
`bash scripts/reproduce.sh`), the remainder is DVC's and the processes' start-up plus the set-up.
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def kind(stage: str) -> str:
    head = stage.split("-")[0]
    return stage.rsplit("-", 1)[0] if head == "rollout" else head


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--total", type=float, help="the whole command's measured wall time (s)")
    parser.add_argument("--timings", type=Path, default=ROOT / "outputs" / "timings")
    args = parser.parse_args()
    wall: dict[str, float] = collections.defaultdict(float)
    per_seed: dict[str, float] = collections.defaultdict(float)
    count: collections.Counter[str] = collections.Counter()
    for path in sorted(args.timings.glob("*.json")):
        data = json.loads(path.read_text())
        k = kind(path.stem)
        wall[k] += float(data.get("wall_time_s", 0.0))
        per_seed[k] += sum(float(v) for v in data.get("per_seed_s", {}).values())
        count[k] += 1
    print(f"{'stage kind':24s} {'stages':>6s} {'wall s':>8s} {'per-seed s':>11s}")
    for k in sorted(wall, key=lambda k: -wall[k]):
        print(f"{k:24s} {count[k]:6d} {wall[k]:8.1f} {per_seed[k]:11.1f}")
    total = sum(wall.values())
    print(f"{'stages in all':24s} {sum(count.values()):6d} {total:8.1f} {sum(per_seed.values()):11.1f}")
    if args.total is not None:
        rest = args.total - total
        print(f"the rest of {args.total:.0f} s (DVC, process start-up, set-up): {rest:.0f} s, "
              f"{rest / max(1, sum(count.values())):.1f} s a stage")


if __name__ == "__main__":
    main()
