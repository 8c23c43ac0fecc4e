"""Print the headline table of outputs/report/results.json (python -m pipeline.headline)."""

from __future__ import annotations

import json
import sys

from pipeline.config import ROOT
from pipeline.report import NAMES, fmt


def main() -> None:
    path = ROOT / "outputs" / "report" / "results.json"
    if not path.exists():
        print(f"{path} not found: run `dvc repro` first", file=sys.stderr)
        raise SystemExit(2)
    results = json.loads(path.read_text())
    print(f"{'method':<20}{'collisions':>11}{'coll./m':>11}{'departures':>11}{'dep./m':>11}{'Bhattacharyya':>15}")
    for m, data in results["methods"].items():
        f = data["final"]
        print(f"{NAMES[m]:<20}{fmt(f['collisions']):>11}{fmt(f['collision_rate']):>11}{fmt(f['departures']):>11}"
              f"{fmt(f['departure_rate']):>11}{fmt(f['bhattacharyya']):>15}")
    if "safety" in results:
        s = results["safety"]
        print(f"\ntau = {fmt(results['tau'])}; from P-hat: coll./m {fmt(s['inside']['collision_rate'])}, "
              f"dep./m {fmt(s['inside']['departure_rate'])}; from P-hat': coll./m {fmt(s['outside']['collision_rate'])}, "
              f"dep./m {fmt(s['outside']['departure_rate'])}")


if __name__ == "__main__":
    main()
