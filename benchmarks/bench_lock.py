"""What dvc.lock's size costs every stage of `dvc repro`.

After each stage DVC re-reads the whole dvc.lock with ruamel.yaml's round-trip parser (pure
Python) and writes it back, so a stage's overhead grows with the lock: in a fresh clone the
committed lock is full-sized from the first stage on. This times `dvc repro` of STAGES trivial
chained stages (`echo i > o_i`) in a scratch DVC repository whose dvc.lock starts as each given
lock (its entries kept beside the trivial stages', as DVC keeps them), the runs interleaved, and
prints the median seconds per stage and the ratio to the first lock.

    python benchmarks/bench_lock.py                          # no lock, then the committed dvc.lock
    python benchmarks/bench_lock.py none ea1cbce:dvc.lock dvc.lock   # before/after a change
    python benchmarks/bench_lock.py none bc5382b:dvc.lock dvc.lock 'bc5382b:dvc.lock#-thriftydagger(-|$)'

A lock is `none` (no file), a path, or REV:PATH (git show of this checkout), optionally followed by
#REGEX: only the entries whose stage names match it (re.search), the rest dropped as pipeline.params
prunes a lock. With the DAG split over one dvc.yaml per method (pipeline.dag), DVC rewrites the lock
of the file whose stage ran: the root's (the shared stages) or one method's, which the last example
models from the one-file lock of bc5382b (ThriftyDAgger's, the largest: 22 of its ~100 entries).
"""

from __future__ import annotations

import argparse
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent


def lock_text(spec: str) -> str | None:
    if spec == "none":
        return None
    spec, _, pattern = spec.partition("#")
    if ":" in spec and not Path(spec).exists():
        text = subprocess.run(["git", "show", spec], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    else:
        text = Path(spec).read_text()
    return only(text, pattern) if pattern else text


def only(text: str, pattern: str) -> str:
    """The lock `text` with only the entries whose names match `pattern`, every kept line as it was."""
    from pipeline.params import prune_lock

    names = {name for name in (yaml.safe_load(text) or {}).get("stages", {}) if re.search(pattern, name)}
    with tempfile.TemporaryDirectory() as tmp:
        lock = Path(tmp) / "dvc.lock"
        lock.write_text(text)
        prune_lock(lock, names)
        return lock.read_text()


def scratch_repo(path: Path, stages: int) -> None:
    path.mkdir(parents=True)
    subprocess.run(["git", "init", "-q"], cwd=path, check=True)
    subprocess.run([sys.executable, "-m", "dvc", "init", "-q"], cwd=path, check=True)
    chain = {f"bench-{i}": {"cmd": f"echo {i} > o_{i}", "deps": [f"o_{i - 1}"] if i else [], "outs": [f"o_{i}"]}
             for i in range(stages)}
    (path / "dvc.yaml").write_text(yaml.safe_dump({"stages": chain}, sort_keys=False))


def time_repro(path: Path, lock: str | None, stages: int) -> float:
    """Seconds per stage of one `dvc repro` from no outputs, no cache and the given lock."""
    for out in path.glob("o_*"):
        out.unlink()
    shutil.rmtree(path / ".dvc" / "cache", ignore_errors=True)
    shutil.rmtree(path / ".dvc" / "tmp", ignore_errors=True)
    (path / "dvc.lock").unlink(missing_ok=True)
    if lock is not None:
        (path / "dvc.lock").write_text(lock)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "dvc", "repro", "-q"], cwd=path, check=True, capture_output=True)
    return (time.perf_counter() - start) / stages


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("locks", nargs="*", default=["none", "dvc.lock"], help="none, a path or REV:PATH")
    parser.add_argument("--stages", type=int, default=6)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    texts = [lock_text(spec) for spec in args.locks]
    times: list[list[float]] = [[] for _ in texts]
    with tempfile.TemporaryDirectory() as tmp:
        repos = [Path(tmp) / f"repo_{i}" for i in range(len(texts))]
        for repo in repos:
            scratch_repo(repo, args.stages)
        for _ in range(args.repeats):
            for i, (repo, text) in enumerate(zip(repos, texts)):
                times[i].append(time_repro(repo, text, args.stages))
    medians = [statistics.median(t) for t in times]
    print(f"dvc repro of {args.stages} trivial stages, median of {args.repeats}, seconds per stage:")
    for spec, text, med in zip(args.locks, texts, medians):
        entries = len((yaml.safe_load(text) or {}).get("stages", {})) if text else 0
        size = f"{len(text.encode()) / 1024:.0f} KiB, {entries} entries" if text else "no lock"
        print(f"  {spec:<28}{med:7.2f} s   x{med / medians[0]:.2f}   ({size})")


if __name__ == "__main__":
    main()
