"""A stage process's start-up: its wall time from exec to exit less the stage's own work.

Runs `python -m pipeline.<stage> ARGS` REPEATS times in a checkout whose outputs/ already hold the
stage's inputs (by default the aggregate stage of the smoke protocol, whose work is a few tens of
milliseconds), and reads the stage's own wall time (the work over its seeds, from the moment its
config is loaded and checked) from outputs/timings/<stage id>.json; what is left is Python's start,
the imports, reading and checking params.yaml and the DVC files, and the exit. Prints the medians,
and with --import the modules of note a bare `import pipeline.<stage>` loads.

    python -m pipeline.params protocol=smoke eval=smoke && dvc repro pipeline/dags/bc/dvc.yaml:rollout-bc-1
    python benchmarks/bench_startup.py                         # this checkout: aggregate method=bc epoch=1
    python benchmarks/bench_startup.py --repo OTHER_CHECKOUT   # the same in another (before/after a change)
    python -X importtime -m pipeline.aggregate method=bc epoch=1 2> imports.txt   # where the imports go
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("gymnasium", "torch", "scipy", "matplotlib", "mlflow", "hydra", "pandas", "sklearn", "tqdm")


def one_run(repo: Path, stage: str, args: list[str], env: dict) -> tuple[float, float]:
    """(process wall seconds, the stage's own wall seconds) of one run."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", f"pipeline.{stage}", *args], cwd=repo, env=env, check=True,
                   capture_output=True)
    wall = time.perf_counter() - start
    sid = "-".join([stage, *(a.partition("=")[2] for a in args if a.startswith(("method=", "epoch=")))])
    return wall, json.loads((repo / "outputs" / "timings" / f"{sid}.json").read_text())["wall_time_s"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repo", type=Path, default=ROOT, help="the checkout to run in (default: this one)")
    parser.add_argument("--stage", default="aggregate")
    parser.add_argument("--args", nargs="*", default=["method=bc", "epoch=1"])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--import", dest="imports", action="store_true", help="also list the heavy modules imported")
    args = parser.parse_args()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}  # as under dvc repro
    one_run(args.repo, args.stage, args.args, env)  # warm-up: bytecode written, files in the page cache
    runs = [one_run(args.repo, args.stage, args.args, env) for _ in range(args.repeats)]
    wall = statistics.median(w for w, _ in runs)
    work = statistics.median(s for _, s in runs)
    startup = statistics.median(w - s for w, s in runs)
    print(f"python -m pipeline.{args.stage} {' '.join(args.args)} in {args.repo} (median of {args.repeats}):")
    print(f"  process {wall:.3f} s, the stage's work {work:.3f} s, start-up and exit {startup:.3f} s")
    if args.imports:
        probe = f"import sys, pipeline.{args.stage}; print(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
        out = subprocess.run([sys.executable, "-c", probe], cwd=args.repo, env=env, capture_output=True, text=True,
                             check=True).stdout.split()
        print(f"  heavy modules a bare import loads: {', '.join(out) or 'none'}")


if __name__ == "__main__":
    main()
