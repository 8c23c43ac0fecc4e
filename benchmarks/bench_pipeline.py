"""The pipeline's per-stage overhead: (dvc repro wall time - the stages' own compute) / stages.

Runs `dvc repro --force` in a fresh copy of the repository (git's tracked files, no outputs)
with the given params overrides (default: the smoke protocol) and reads each stage's own
wall time from outputs/timings/*.json (written by pipeline.runner around the stage's work,
after imports and config loading).

    python benchmarks/bench_pipeline.py                      # smoke protocol, 2 seeds
    python benchmarks/bench_pipeline.py --paper              # the paper protocol, 5 seeds (minutes)
    python benchmarks/bench_pipeline.py --floor              # also DVC's own share of the overhead

--floor then reruns the same DAG (same stages, deps, params and outs, so the same locks) with
every stage's command replaced by a copy of the outputs the first run made: what is left is DVC's
own per-stage work (checking deps, hashing and caching outs, rewriting dvc.lock), and the
difference from the first figure is the stage processes' start-up (Python, imports, params.yaml).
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

import yaml

ROOT = Path(__file__).resolve().parent.parent


def copy_repo(dest: Path, root: Path = ROOT) -> None:
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=root, capture_output=True, text=True,
                           check=True).stdout.split()
    for name in files:
        src = root / name
        committed_input = name.endswith(".gitignore") or name == "outputs/study/study.json"  # the report reads it
        if (name.startswith("outputs/") and not committed_input) or not src.is_file():
            continue
        (dest / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dest / name)
    for lock in dest.rglob("dvc.lock"):  # the root's and each method's (pipeline/dags/<method>/)
        lock.unlink()
    subprocess.run(["git", "init", "-q"], cwd=dest, check=True)


def dvc_floor(repo: Path, env: dict) -> tuple[float, int]:
    """(wall seconds, stages) of `dvc repro --force` of repo's DAG with copying commands (see the doc): each
    DVC file (the root's, each method's) rewritten from its own lock, so each stage rewrites the same lock."""
    saved = repo.parent / "saved"
    shutil.copytree(repo / "outputs", saved / "outputs")
    count = 0
    for lock_file in sorted(repo.rglob("dvc.lock")):
        lock = yaml.safe_load(lock_file.read_text())["stages"]
        wdir = os.path.relpath(repo, lock_file.parent)  # the stages run in the repository root
        stages = {}
        for name, st in lock.items():
            outs = [o["path"] for o in st.get("outs", [])]
            copy = " && ".join(f"mkdir -p {Path(o).parent} && cp -a {saved / o} {o}" for o in outs) or "true"
            stages[name.replace("@", "_")] = {
                "cmd": copy, **({"wdir": wdir} if wdir != "." else {}), "deps": [d["path"] for d in st.get("deps", [])],
                "params": [{f: sorted(keys)} for f, keys in st.get("params", {}).items()], "outs": outs}
        lock_file.with_name("dvc.yaml").write_text(yaml.safe_dump({"stages": stages}, sort_keys=False))
        lock_file.unlink()
        count += len(stages)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "dvc", "repro", "--force"], cwd=repo, env=env, capture_output=True, check=True)
    return time.perf_counter() - start, count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--paper", action="store_true", help="the paper protocol instead of the smoke one")
    parser.add_argument("--floor", action="store_true", help="also time DVC alone on the same DAG (see above)")
    parser.add_argument("--repo", type=Path, default=ROOT, help="the checkout to time (default: this one), e.g. an "
                        "older commit's worktree for a before/after figure")
    args = parser.parse_args()
    overrides = [] if args.paper else ["protocol=smoke", "eval=smoke"]
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    with tempfile.TemporaryDirectory() as tmp:
        repo = Path(tmp) / "repo"
        copy_repo(repo, args.repo)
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
        floor = dvc_floor(repo, env) if args.floor else None
    compute = sum(timings.values())
    n = len(stages)
    print(f"dvc repro --force ({'paper' if args.paper else 'smoke'}): {wall:.1f} s wall, {n} stages, "
          f"{compute:.1f} s of the stages' own compute")
    print(f"overhead per stage: {(wall - compute) / n:.2f} s  ((wall - compute) / stages)")
    if floor is not None:
        print(f"of which DVC alone: {floor[0] / floor[1]:.2f} s per stage ({floor[0]:.1f} s for the same {floor[1]} "
              f"stages copying their outputs); the stage processes: {(wall - compute - floor[0]) / n:.2f} s")
    for name, t in sorted(timings.items(), key=lambda kv: -kv[1])[:8]:
        print(f"  {name:<22}{t:8.2f} s")


if __name__ == "__main__":
    main()
