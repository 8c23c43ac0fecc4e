"""The pipeline's per-stage overhead: (dvc repro wall time - the stages' own compute) / stages.

Runs `dvc repro --force` in a fresh copy of the repository (git's tracked files, no outputs)
with the given params overrides (default: the smoke protocol) and reads each stage's own
wall time from outputs/timings/*.json (written by pipeline.common around the stage's work,
after imports and config loading).

    python benchmarks/bench_pipeline.py                      # smoke protocol, 2 seeds
    python benchmarks/bench_pipeline.py --paper              # the paper protocol, 5 seeds (minutes)
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def copy_repo(dest: Path) -> None:
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split()
    for name in files:
        src = ROOT / name
        if (name.startswith("outputs/") and not name.endswith(".gitignore")) or not src.is_file():
            continue
        (dest / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dest / name)
    (dest / "dvc.lock").unlink(missing_ok=True)
    subprocess.run(["git", "init", "-q"], cwd=dest, check=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--paper", action="store_true", help="the paper protocol instead of the smoke one")
    args = parser.parse_args()
    overrides = [] if args.paper else ["protocol=smoke", "eval=smoke"]
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    with tempfile.TemporaryDirectory() as tmp:
        repo = Path(tmp)
        copy_repo(repo)
        subprocess.run([sys.executable, "-m", "pipeline.params", *overrides], cwd=repo, env=env, check=True,
                       capture_output=True)
        start = time.perf_counter()
        run = subprocess.run([sys.executable, "-m", "dvc", "repro", "--force"], cwd=repo, env=env, capture_output=True,
                             text=True)
        wall = time.perf_counter() - start
        if run.returncode != 0:
            print(run.stdout[-3000:], run.stderr[-3000:], file=sys.stderr)
            raise SystemExit(1)
        stages = [line for line in run.stdout.splitlines() if line.startswith("Running stage")]
        timings = {p.stem: json.loads(p.read_text())["wall_time_s"] for p in (repo / "outputs" / "timings").glob("*.json")}
    compute = sum(timings.values())
    n = len(stages)
    print(f"dvc repro --force ({'paper' if args.paper else 'smoke'}): {wall:.1f} s wall, {n} stages, "
          f"{compute:.1f} s of the stages' own compute")
    print(f"overhead per stage: {(wall - compute) / n:.2f} s  ((wall - compute) / stages)")
    for name, t in sorted(timings.items(), key=lambda kv: -kv[1])[:8]:
        print(f"  {name:<22}{t:8.2f} s")


if __name__ == "__main__":
    main()
