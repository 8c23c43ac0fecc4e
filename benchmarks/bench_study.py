"""The condition study's engines: the smoke spec's wall under engine=ray against engine=local, and
what the engine itself costs per unit.

    python benchmarks/bench_study.py                       # conf/study/smoke.yaml, local then ray
    python benchmarks/bench_study.py --engines local       # one engine
    python benchmarks/bench_study.py --spec conf/study/default.yaml --only a,b

For each engine, in a fresh folder with its own MLflow store:
- cold: `python -m pipeline.study spec=... engine=E` from nothing (the study's whole wall);
- rerun: the same command again, every unit finished: the engine's start, each unit's dispatch to a
  worker (its imports, its done check, its MLflow check) and the summary, with no training;
and, in this process, the engine alone: its start, the first map of a trivial function over N
items (the workers' start), then the per-item cost of a warm map. study.json of every engine is
compared byte for byte with the first engine's.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
ENV = {**os.environ, "PYTHONUNBUFFERED": "1", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}


def study(folder: Path, spec: str, engine: str, extra: list[str]) -> float:
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "pipeline.study", f"spec={spec}", f"engine={engine}",
                           f"out={folder / 'study'}", f"tracking.uri=sqlite:///{folder / 'mlflow.db'}", *extra],
                          cwd=ROOT, env=ENV, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        sys.exit(f"engine={engine} failed:\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}")
    return wall


def dispatch(engine: str, items: int) -> dict:
    """The engine alone: start, a first (cold) map of `json.dumps` over `items`, the per-item cost of a warm map."""
    from pipeline.studies.engines import EngineConfig, started

    start = time.perf_counter()
    with started(EngineConfig(engine), Path(tempfile.mkdtemp())) as run_all:
        up = time.perf_counter()
        run_all(json.dumps, list(range(items)))
        cold = time.perf_counter()
        run_all(json.dumps, list(range(items)))
        warm = time.perf_counter()
    return {"start_s": round(up - start, 2), "first_map_s": round(cold - up, 2),
            "warm_per_item_ms": round(1000 * (warm - cold) / items, 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", default="conf/study/smoke.yaml")
    parser.add_argument("--engines", default="local,ray")
    parser.add_argument("--only", default=None, help="conditions to run (only=a,b)")
    parser.add_argument("--items", type=int, default=8, help="items of the trivial map")
    args = parser.parse_args()
    extra = [f"only={args.only}"] if args.only else []
    out: dict[str, dict] = {}
    first: bytes | None = None
    with tempfile.TemporaryDirectory() as tmp:
        for engine in args.engines.split(","):
            folder = Path(tmp) / engine
            cold = study(folder, args.spec, engine, extra)
            rerun = study(folder, args.spec, engine, extra)
            data = (folder / "study" / "study.json").read_bytes()
            first = data if first is None else first
            units = len(json.loads(data)["conditions"])
            out[engine] = {"cold_s": round(cold, 1), "rerun_s": round(rerun, 1), "units": units,
                           "study_json_same_as_first": data == first, **dispatch(engine, args.items)}
            print(engine, json.dumps(out[engine]), flush=True)
    if "local" in out and "ray" in out:
        out["ray_over_local"] = round(out["ray"]["cold_s"] / out["local"]["cold_s"], 2)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
