"""Print the headline of outputs/report/results.json (python -m pipeline.headline)."""

from __future__ import annotations

from hgd.algorithms.methods import display_name
from hgd.errors import HgdError
from hgd.evaluation.stats import verdict_word
from pipeline.base.errors import fail
from pipeline.base.config import ROOT
from pipeline.base.json_readers import read_results
from pipeline.reporting.markdown import interval

COLUMNS = (("collision_rate", "collisions /m"), ("departure_rate", "departures /m"), ("stall_rate", "stalls /m"),
           ("progress", "progress"), ("bhattacharyya", "Bhattacharyya"))


def main() -> None:
    path = ROOT / "outputs" / "report" / "results.json"
    if not path.exists():
        fail(f"{path} not found: run `dvc repro` first")
    try:
        results = read_results(path)
    except HgdError as exc:
        fail(exc)
    print(f"mean [95 % interval] over training seeds {', '.join(map(str, results['seeds']))}")
    rows = [["method", *(label for _, label in COLUMNS)]]
    rows += [[display_name(m), *(interval(d.get("final", {}).get(k)) for k, _ in COLUMNS)] for m, d in results["methods"].items()]
    widths = [max(len(r[i]) for r in rows) + 2 for i in range(len(rows[0]))]
    for r in rows:
        print("".join(c.ljust(w) for c, w in zip(r, widths)))
    print()
    for k, c in results.get("claims", {}).items():
        print(f"{k:<6}{verdict_word(c):<11} {c.get('sentence', '')}")


if __name__ == "__main__":
    main()
