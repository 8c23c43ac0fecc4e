"""Did this clone's `dvc repro` reproduce a revision's committed run? (python -m pipeline.verify [REV])

After a `dvc repro` in a clone, every DVC file's lock in the working tree records the md5 of each stage
output as the stages made it here. This compares them, output by output, with the committed locks of a
revision (default HEAD), and prints:

- identical: how many outputs have the committed md5;
- differing: each output whose md5 differs, with the stage that made it (and any stage or output one side
  has and the other lacks);
- for each figure of outputs/report/results.json (an entry with a mean and a 95 % interval) that differs
  from the committed one, whether its mean lies within the committed interval.

Exit 0 only when every output is identical; 1 when any differs (2: the revision or a lock cannot be read).
What a difference means: on another CPU with `HGD_PIN_CPU=0` or a variable of pipeline.base.cpu set by
hand, the kernels round differently (figures within their intervals, robot-gated rollouts diverging); at
a revision whose code differs from the working tree, the code changed the results; with the pins on, the
same code and config, a difference is a defect: report it with this output.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import yaml

from hgd.errors import DataError
from pipeline.base.config import ROOT
from pipeline.base.errors import fail

RESULTS = "outputs/report/results.json"
PROVENANCE = ("git_commit", "hgd_sha256")  # results.json keys naming the code, not the results
UNSTABLE = ("outputs/tracking", "outputs/mlflow.db")  # outputs carrying MLflow's run ids: new on every run
COMMITTED = ("outputs/report",)  # outputs carrying the git commit: left out of a shipped reference


def lock_paths(root: Path = ROOT) -> list[str]:
    """The repository-relative paths of the locks beside every DVC file of the working tree."""
    files = [root / "dvc.yaml", *sorted((root / "pipeline" / "dags").glob("*/dvc.yaml"))]
    return [str(f.parent.relative_to(root) / "dvc.lock") if f.parent != root else "dvc.lock" for f in files]


def outputs(lock: Mapping[str, Any] | None) -> dict[str, tuple[str, str | None]]:
    """{output path: (stage, md5)} of a parsed dvc.lock (None or empty: no output)."""
    found: dict[str, tuple[str, str | None]] = {}
    for stage, entry in ((lock or {}).get("stages") or {}).items():
        for out in (entry or {}).get("outs") or []:
            found[str(out["path"])] = (stage, out.get("md5"))
    return found


def compare_locks(committed: Mapping[str, Any], here: Mapping[str, Any]) -> dict[str, Any]:
    """``{"identical": n, "differing": [(stage, path, why)]}`` over the outputs of two sets of locks
    ({lock path: parsed lock or None}); an output only one side has is differing too. The tracking's
    outputs (MLflow's run ids, new on every run) are left out; the report's folder is compared, and its
    figures again one by one (compare_figures)."""
    old = {p: v for lock in committed.values() for p, v in outputs(lock).items() if not p.startswith(UNSTABLE)}
    new = {p: v for lock in here.values() for p, v in outputs(lock).items() if not p.startswith(UNSTABLE)}
    identical, differing = 0, []
    for path in sorted(old.keys() | new.keys()):
        if path not in new:
            differing.append((old[path][0], path, "not made here (its stage did not run, or is gone)"))
        elif path not in old:
            differing.append((new[path][0], path, "not in the committed run"))
        elif old[path][1] != new[path][1]:
            differing.append((new[path][0], path, f"md5 {new[path][1]} here, {old[path][1]} committed"))
        else:
            identical += 1
    return {"identical": identical, "differing": differing}


def _figures(node: Any, path: str = "") -> Iterator[tuple[str, Mapping[str, Any]]]:
    """Every {mean, ci} entry of a results.json tree, by its dotted path."""
    if isinstance(node, Mapping):
        if "mean" in node and "ci" in node:
            yield path, node
            return
        for k, v in node.items():
            yield from _figures(v, f"{path}.{k}" if path else str(k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _figures(v, f"{path}[{i}]")


def compare_figures(committed: Mapping[str, Any], here: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Each figure whose mean or interval differs: {path, committed, here, within} (within: the mean here
    lies inside the committed 95 % interval; None where either has no mean or the committed no interval)."""
    old, new = dict(_figures(committed)), dict(_figures(here))
    out = []
    for path in sorted(old.keys() & new.keys()):
        a, b = old[path], new[path]
        if a.get("mean") == b.get("mean") and a.get("ci") == b.get("ci"):
            continue
        ci, mean = a.get("ci"), b.get("mean")
        within = None if not ci or not isinstance(mean, (int, float)) else bool(ci[0] <= mean <= ci[1])
        out.append({"path": path, "committed": a.get("mean"), "here": mean, "ci": ci, "within": within})
    return out


def _git_show(rev: str, path: str, root: Path) -> str | None:
    run = subprocess.run(["git", "show", f"{rev}:{path}"], cwd=root, capture_output=True, text=True)
    return run.stdout if run.returncode == 0 else None


def verify(rev: str = "HEAD", root: Path = ROOT) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """(compare_locks of rev's locks against the working tree's, compare_figures of results.json)."""
    if subprocess.run(["git", "rev-parse", "--verify", f"{rev}^{{commit}}"], cwd=root,
                      capture_output=True).returncode != 0:
        raise DataError(f"revision {rev!r} is not a commit of the repository at {root}")
    paths = lock_paths(root)
    committed, here = {}, {}
    for p in paths:
        try:
            committed[p] = yaml.safe_load(_git_show(rev, p, root) or "null")
            here[p] = yaml.safe_load((root / p).read_text()) if (root / p).exists() else None
        except yaml.YAMLError as exc:
            raise DataError(f"{p}: not a readable DVC lock ({exc})") from None
    figures: list[dict[str, Any]] = []
    text = _git_show(rev, RESULTS, root)
    if text is not None and (root / RESULTS).exists():
        try:
            figures = compare_figures(json.loads(text), json.loads((root / RESULTS).read_text()))
        except ValueError as exc:
            raise DataError(f"{RESULTS}: not valid JSON ({exc})") from None
    return compare_locks(committed, here), figures


def reference(root: Path = ROOT) -> dict[str, str]:
    """{output: md5} of the run recorded in the working tree's locks, for a shipped reference
    (tests/data/smoke_md5.json): every stage output but the report's and the tracking's, which carry the
    git commit and MLflow's run ids; results.json enters without its provenance (git_commit, hgd_sha256)."""
    here = {p: yaml.safe_load((root / p).read_text()) if (root / p).exists() else None for p in lock_paths(root)}
    found = {path: md5 for lock in here.values() for path, (_, md5) in outputs(lock).items()
             if not path.startswith(UNSTABLE + COMMITTED) and md5 is not None}
    results = root / RESULTS
    if results.exists():
        data = {k: v for k, v in json.loads(results.read_text()).items() if k not in PROVENANCE}
        found[f"{RESULTS} without provenance"] = hashlib.md5(json.dumps(data, sort_keys=True).encode()).hexdigest()
    return dict(sorted(found.items()))


def compare_reference(expected: Mapping[str, str], here: Mapping[str, str], stages: Mapping[str, str]) -> list[str]:
    """A line per output whose md5 differs from `expected` (or that one side lacks), naming the stage that
    makes it (`stages`: {output: stage}); [] when every output matches."""
    lines = []
    for path in sorted(expected.keys() | here.keys()):
        if expected.get(path) != here.get(path):
            lines.append(f"{stages.get(path, 'report')}: {path}: {here.get(path)} here, {expected.get(path)} in the reference")
    return lines


def report(locks: Mapping[str, Any], figures: list[dict[str, Any]], rev: str) -> str:
    """The lines `main` prints."""
    lines = [f"identical: {locks['identical']} outputs match {rev}'s locks"]
    if locks["differing"]:
        lines.append(f"differing: {len(locks['differing'])}")
        lines += [f"  {stage}: {path} ({why})" for stage, path, why in locks["differing"]]
    if figures:
        inside = sum(1 for f in figures if f["within"])
        lines.append(f"results.json: {len(figures)} figures differ, {inside} of them within the committed 95 % interval")
        lines += [f"  {f['path']}: {f['here']!r} here, {f['committed']!r} committed, interval {f['ci']} "
                  f"({'within' if f['within'] else 'outside' if f['within'] is False else 'no interval'})"
                  for f in figures]
    return "\n".join(lines)


USAGE = ("usage: python -m pipeline.verify [REVISION]   (default HEAD)\n"
         "       python -m pipeline.verify --reference FILE | --write-reference FILE   (a shipped {output: md5})")


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) == 2 and args[0] in ("--reference", "--write-reference"):
        return _reference(args[0], Path(args[1]))
    if len(args) > 1 or (args and args[0].startswith("-")):
        print(USAGE, file=sys.stderr)
        return 2
    rev = args[0] if args else "HEAD"
    try:
        locks, figures = verify(rev)
    except DataError as exc:
        fail(exc)
    print(report(locks, figures, rev))
    return 0 if not locks["differing"] else 1


def _reference(flag: str, path: Path) -> int:
    """--write-reference: write the working tree's run as a reference; --reference: compare it with one."""
    here = reference()
    if flag == "--write-reference":
        path.write_text(json.dumps(here, indent=1) + "\n")
        print(f"wrote {len(here)} outputs' md5 to {path}")
        return 0
    try:
        expected = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        fail(f"{path}: not a readable reference ({exc})")
    stages = {p: stage for p_lock in lock_paths() if (ROOT / p_lock).exists()
              for p, (stage, _) in outputs(yaml.safe_load((ROOT / p_lock).read_text())).items()}
    lines = compare_reference(expected, here, stages)
    print(f"identical: {len(expected) - len(lines)} of {len(expected)} outputs of {path}")
    print("\n".join(["differing:", *(f"  {line}" for line in lines)]) if lines else "", end="\n" if lines else "")
    return 0 if not lines else 1


if __name__ == "__main__":
    raise SystemExit(main())
