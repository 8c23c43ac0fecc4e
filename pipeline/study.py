"""The condition study: where do the paper's claims hold?

    python -m pipeline.study [spec=FILE] [engine=local|ray|submitit] [engine.<key>=...] [jobs=N]
                             [tracking=local|server] [tracking.<key>=...] [only=a,b] [out=DIR] [summarise=true]
    python -m pipeline.study --status [spec=FILE] [only=a,b] [out=DIR]

The spec (conf/study/default.yaml; pipeline.studies.spec) lists two-level factors, a design (full or
half factorial), methods, seeds and extra conditions. Each condition is the main job's configuration
with its overrides, run for its methods over the spec's seeds into <out>/<condition>/ with the same
stages, report and claims as the main job: one unit of work (pipeline.studies.units), submitted
through the engine `engine=` names (pipeline.studies.engines: joblib on this machine by default, Ray tasks,
or submitit jobs for SLURM; `jobs=N` is engine.jobs, the units at once on this machine).

Resumable: a finished condition is not recomputed, an interrupted one resumes after its last
finished stage, wherever the rerun runs it. A condition finished at another fingerprint (its
config, methods or the hgd sources changed) is stale: a run names and recomputes it, a summary
refuses it, never mixing it with today's. `--status` lists the conditions done, stale and to do,
and the time left (the finished conditions' mean wall time per condition to run). Every condition composes, the engine connects and the
MLflow store answers before any work, so a bad key, an unknown engine or an unreachable cluster or
server stops the study naming the key (exit 2). MLflow (pipeline.studies.tracking): one parent run
per study, a child run per condition x method x seed. At the end <out>/study.json (per condition:
overrides, per-method final figures with intervals and per-seed values, learning curves, claims;
the designs; the main effects), study.md and study.png are written. `summarise=true` rebuilds them
from the finished conditions without training.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

from omegaconf import DictConfig

from hgd.errors import ConfigError, HgdError
from pipeline.base import config as C
from pipeline.base.atomic import write_bytes, write_json, write_text
from pipeline.base.errors import fail
from pipeline.studies.engines import EngineConfig, engine_config, started
from pipeline.tracking.provenance import git_commit, science_sha256
from pipeline.studies.spec import SPEC, compose_condition, conditions, designs, read_spec, spec_name
from pipeline.studies.summary import effects, figure, render, summary_entry
from pipeline.studies.tracking import close_study_run, connect, open_study_run
from pipeline.studies.units import (
    Unit,
    done_record,
    finished,
    finished_results,
    fingerprint,
    record,
    run_unit,
    state,
)
from pipeline.track import ending

OUT = C.ROOT / "outputs" / "study"
KEYS = ("spec", "only", "jobs", "out", "summarise", "engine", "tracking")
USAGE = ("pipeline.study takes spec=FILE engine=local|ray|submitit engine.<key>=... jobs=N tracking=local|server "
         "tracking.<key>=... only=a,b out=DIR summarise=true|false")


def parse_args(argv: list[str]) -> dict[str, str]:
    bad = [a for a in argv if "=" not in a]
    args = dict(a.split("=", 1) for a in argv if "=" in a)
    unknown = sorted(k for k in args if k not in KEYS and not k.startswith(("engine.", "tracking.")))
    if bad or unknown:
        raise ConfigError(f"{USAGE}, got {' '.join(bad + unknown)}")
    if args.get("summarise", "false") not in ("true", "false"):
        raise ConfigError(f"summarise must be true or false, got {args['summarise']!r}")
    return args


def engine_of(args: dict[str, str]) -> EngineConfig:
    """engine=, engine.<key>= and jobs= (engine.jobs, as before the engines)."""
    picked = {k: v for k, v in args.items() if k == "engine" or k.startswith("engine.")}
    if "jobs" in args:
        picked.setdefault("engine.jobs", args["jobs"])
    return engine_config(picked)


def tracking_of(args: dict[str, str]) -> DictConfig:
    """The tracking section that `tracking=` and `tracking.<key>=` compose (conf/tracking/, TrackingSchema)."""
    overrides = [f"tracking={args['tracking']}"] if "tracking" in args else []
    overrides += [f"{k}={v}" for k, v in args.items() if k.startswith("tracking.")]
    return C.compose(overrides).tracking


def study_key(name: str, seeds: list, conds: list[dict], cfgs: list[DictConfig]) -> str:
    """What makes a rerun the same study (its MLflow parent run is resumed): spec, seeds, conditions and
    each condition's fingerprint (its config, methods and the hgd sources: a change computes anew)."""
    text = json.dumps([name, seeds, [[c["name"], fingerprint(cfg, c)] for c, cfg in zip(conds, cfgs)]])
    return hashlib.sha256(text.encode()).hexdigest()


def main(argv: list[str] | None = None) -> dict:
    argv = list(sys.argv[1:] if argv is None else argv)
    show_status = "--status" in argv
    argv = [a for a in argv if a != "--status"]
    try:
        args = parse_args(argv)
        path = Path(args.get("spec", SPEC))
        spec = read_spec(path)
        seeds = list(spec["seeds"])
        conds = conditions(spec)
        if "only" in args:
            wanted = args["only"].split(",")
            missing = sorted(set(wanted) - {c["name"] for c in conds})
            if missing:
                raise ConfigError(f"unknown study condition(s) {', '.join(missing)} (known: {', '.join(c['name'] for c in conds)})")
            conds = [c for c in conds if c["name"] in wanted]
        cfgs = [compose_condition(c, seeds) for c in conds]  # every condition composes before any work
        if show_status:
            return status(conds, cfgs, Path(args.get("out", OUT)).resolve(), engine_of(args).jobs)
        engine, summarise = engine_of(args), args.get("summarise") == "true"
        tracker = None if summarise else connect(tracking_of(args))  # an unreachable store stops it here
        name = spec_name(path)
        study = {"seeds": seeds, "spec": name, "designs": designs(spec, path), "git_commit": git_commit(),
                 "fingerprint": study_key(name, seeds, conds, cfgs),
                 "hgd_sha256": science_sha256()}  # every condition summarised is finished at these sources
    except (HgdError, ValueError) as exc:
        fail(exc)
    root = Path(args.get("out", OUT)).resolve()  # absolute: a worker's working folder is not this one's
    if summarise:  # no training: the summary of the finished conditions
        try:
            results = [finished_results(c, cfg, root) for c, cfg in zip(conds, cfgs)]
        except HgdError as exc:
            fail(exc)
        return finish(study, spec, root, conds, results)
    print(f"study: {len(conds)} conditions x seeds {seeds} on engine {engine.kind}, into {root}", flush=True)
    run = None
    try:
        with started(engine, root) as run_all:  # an unknown or unreachable engine stops it here, before any work
            run = open_study_run(tracker, root, Path(name).stem, study_key(name, seeds, conds, cfgs),
                                 {"spec": name, "engine": engine.kind, "git_commit": git_commit(),
                                  "seeds": ",".join(map(str, seeds)), "conditions": str(len(conds))})
            for c, cfg in zip(conds, cfgs):
                if state(c, cfg, root) == "stale":
                    commit = done_record(c, root).get("git_commit") or "an unknown commit"
                    print(f"study: condition {c['name']} is stale (finished at {commit} "
                          "under another config, methods or hgd sources): recomputing it", flush=True)
            units = [Unit(c, cfg, root, engine.cpus, run) for c, cfg in zip(conds, cfgs)]
            results = [finished(u) for u in units]  # a finished unit goes to no worker: its runs are logged here
            results = [r if r is None else record(u, r) for u, r in zip(units, results)]
            todo = [u for u, r in zip(units, results) if r is None]
            print(f"study: {len(units) - len(todo)} conditions finished before, {len(todo)} to run", flush=True)
            computed = iter(run_all(run_unit, todo) if todo else [])
            results = [next(computed) if r is None else r for r in results]
    except BaseException as exc:
        close_study_run(run, root, study, "", ending(exc))
        if isinstance(exc, HgdError):
            fail(exc)
        if isinstance(exc, Exception):  # a unit failed or its worker died: what finished stays finished
            fail(f"study stopped: {type(exc).__name__}: {str(exc).strip().splitlines()[-1] if str(exc).strip() else ''}\n"
                 "rerun the same command to resume (finished conditions and stages are not recomputed)", 1)
        raise
    mixed = [c["name"] for c, cfg in zip(conds, cfgs) if state(c, cfg, root) != "done"]
    if mixed:  # e.g. a worker with another checkout of hgd, or hgd edited while the study ran
        close_study_run(run, root, study, "", "FAILED")
        fail(f"study: condition(s) {', '.join(mixed)} finished at another fingerprint than this launcher's (another "
             "checkout's or an edited hgd, or another config): no summary mixes them; rerun to recompute them", 1)
    out = finish(study, spec, root, conds, results)
    close_study_run(run, root, out, render(out))
    return out


def status(conds: list[dict], cfgs: list[DictConfig], root: Path, jobs: int = 1) -> dict:
    """Each condition's state (done, stale, to do), and the time left: the mean wall time of the conditions
    done (each ran beside others, as the engine's `jobs` units at once), times the conditions to run,
    over `jobs` (printed and returned)."""
    rows = [(c, state(c, cfg, root), done_record(c, root)) for c, cfg in zip(conds, cfgs)]
    times = [r["wall_s"] for _, st, r in rows if st == "done" and isinstance(r.get("wall_s"), (int, float))]
    left = sum(1 for _, st, _ in rows if st != "done")
    per = sum(times) / len(times) if times else None
    estimate = None if per is None else per * -(-left // max(jobs, 1))  # rounds of `jobs` units at once
    for c, st, r in rows:
        made = f" at {str(r.get('git_commit'))[:10]}, {r['wall_s']:.0f} s" if st != "to do" and "wall_s" in r else ""
        print(f"{st:<6} {c['name']}{made}")
    counts = {st: sum(1 for _, s_, _ in rows if s_ == st) for st in ("done", "stale", "to do")}
    when = "unknown (no condition done at today's fingerprint to time)" if estimate is None else \
        f"about {estimate / 3600:.1f} h ({left} conditions, {jobs} at once, {per / 60:.0f} min each)"
    print(f"study: {counts['done']} done, {counts['stale']} stale, {counts['to do']} to do; time left {when}")
    return {"conditions": {c["name"]: st for c, st, _ in rows}, **counts, "seconds_left": estimate}


def finish(study: dict, spec: dict, root: Path, conds: list[dict], results: list[dict]) -> dict:
    """study.json, study.md and study.png from the conditions' results."""
    study = {**study, "conditions": [summary_entry(c, r) for c, r in zip(conds, results)]}
    for entry, c in zip(study["conditions"], conds):  # the fingerprint and commit each condition ran at
        done = done_record(c, root)
        entry["fingerprint"], entry["git_commit"] = done.get("fingerprint"), done.get("git_commit") or entry["git_commit"]
    study["effects"] = effects(study, {f: list(levels) for f, levels in (spec.get("factors") or {}).items()})
    write_json(root / "study.json", study)
    write_text(root / "study.md", render(study))
    write_bytes(root / "study.png", figure(study))
    print(render(study))
    return study


if __name__ == "__main__":
    main()
