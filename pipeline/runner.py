"""The stage runner, what every stage shares: its context, its command line, progress, the loop over seeds,
metrics files.

A stage is a function `run(ctx, **args) -> metrics` for one training seed: ctx.cfg has that
seed in `seed`, ctx.layout names that seed's files (a function marked `across_seeds = True`,
the report, runs once over every seed's artifacts instead). The scaffold here runs it for every seed
of `protocol.seeds` (in parallel over the cores, each seed in its own forked process: the results do
not depend on how many run at once), then writes outputs/metrics/<stage>.json (every seed's
metrics; identical runs give identical files) and outputs/timings/<stage>.json (wall times,
which differ on every run). Stages never talk to MLflow: the `track` stage logs what they
wrote, in one go (pipeline.tracking).
"""

from __future__ import annotations

import os
import re
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf
from threadpoolctl import threadpool_limits

from hgd.algorithms.critic import RiskCritic
from hgd.algorithms.records import Records
from hgd.errors import ConfigError, DataError, HgdError
from hgd.experts.gate import GateConfig
from hgd.novice.ensemble import Ensemble
from hgd.world.observation import implausible
from pipeline.base.atomic import commit, staged, write_json
from pipeline.base.config import DVC_FILE, ROOT, load_params, world
from pipeline.base.errors import fail
from pipeline.base.layout import Layout
from pipeline.base.readers import read_critic, read_json, read_novice, read_permitted, read_records, read_tau
from pipeline.stages import DAGS, dvc_file, made_by, plan, stage_id
from pipeline.base.workers import run_all

StageFn = Callable[..., dict]
StageRun = tuple[str, StageFn, dict]  # one run of a stage: its id (pipeline.stages.stage_id), function and arguments
JOBS_ENV = "HGD_JOBS"  # processes per stage (default: the machine's cores)


@dataclass
class StageContext:
    cfg: DictConfig  # the composed config, `seed` set to this context's training seed
    layout: Layout  # names this seed's files
    show_progress: bool = True
    series: list[tuple[str, float, int]] = field(default_factory=list)

    @contextmanager
    def progress(self, total: int, desc: str, unit: str = "label", bar_format: str | None = None) -> Iterator[Any]:
        """A progress bar on a terminal only (nothing on a log file or a pipe); bar_format is tqdm's."""
        from tqdm import tqdm

        bar = tqdm(total=total, desc=f"[seed {self.cfg.seed}] {desc}", unit=unit, leave=False, dynamic_ncols=True,
                   file=sys.stderr, disable=True if not self.show_progress else None, bar_format=bar_format)
        try:
            yield bar
        finally:
            bar.close()

    # -- this seed's upstream artifacts: a missing one names the stage that makes it (pipeline.stages.made_by,
    # worded only where the message is written)
    def dataset(self, method: str | None, epoch: int) -> Records:
        """D after `epoch` epochs of `method` (epoch 0: D_BC), its observations possible in this world."""
        path = self.layout.dataset(method, epoch)
        records = read_records(path, partial(made_by, "datasets", method, epoch))
        wrong = implausible(records.obs, world(self.cfg))
        if wrong:
            raise DataError(f"{path}: {wrong}")
        return records

    def novice(self, method: str | None, epoch: int) -> Ensemble:
        """N_{epoch+1} of `method` (epoch 0: N_1)."""
        return read_novice(self.layout.novice(method, epoch), partial(made_by, "novices", method, epoch))

    def fits(self, owners: list[tuple[str | None, int]]) -> dict[str, float]:
        """Of the fits of the novices of `owners` ((method, epoch) pairs; stage train's fit.json beside each):
        fits_stopped_early, the share that stopped before the epoch cap, and epochs_run, their mean epochs."""
        reports = [read_json(self.layout.fit_report(m, i), partial(made_by, "novices", m, i),
                             types={"epochs_run": int, "stopped_early": bool}) for m, i in owners]
        return {"fits_stopped_early": sum(r["stopped_early"] for r in reports) / len(reports),
                "epochs_run": sum(r["epochs_run"] for r in reports) / len(reports)}

    def gate(self) -> GateConfig:
        """The human gate's settings with P fitted to this seed's expert (stage permitted)."""
        return read_permitted(self.layout.permitted(), partial(made_by, "permitted"))[0]

    def rollout(self, method: str, epoch: int) -> Records:
        """D_i and I_i: every step of `method`'s rollouts in `epoch`."""
        return read_records(self.layout.rollout(method, epoch), partial(made_by, "rollouts", method, epoch))

    def critic(self, method: str, epoch: int) -> RiskCritic:
        """ThriftyDAgger's risk critic for `epoch` of `method` (stage critic)."""
        return read_critic(self.layout.critic(method, epoch), partial(made_by, "critics", method, epoch))

    def critic_episodes(self, method: str, epoch: int) -> Records:
        """The novice-only episodes the critic of `epoch` was trained on (stage critic)."""
        return read_records(self.layout.critic_episodes(method, epoch), partial(made_by, "critics", method, epoch))

    def tau(self) -> float | None:
        """This seed's learned threshold (None where HG-DAgger's gate never fired)."""
        return read_tau(self.layout.threshold(), partial(made_by, "threshold"))

    def test_drives(self, method: str) -> Records:
        """The final novice's test drives of `method` (stage evaluate)."""
        return read_records(self.layout.evaluation(method) / "drives.npz", partial(made_by, "evaluation", method))

    def log_series(self, key: str, value: float, step: int) -> None:
        """A point of a curve (e.g. a learning curve with step = expert labels), tracked with the stage."""
        self.series.append((key, float(value), int(step)))


def label_progress(bar: Any) -> Callable[[int, int], None]:
    """A rollout progress callback (labels, steps) drawing labels on the bar, steps beside it."""
    def update(labels: int, steps: int) -> None:
        bar.update(labels - bar.n)
        bar.set_postfix(steps=steps, refresh=False)
    return update


def warn_short(stage: str, seed: int, labels: int, asked: int, budget: str, steps: int) -> None:
    """A collection that ended at its step budget before its label budget says so (once, on stderr)."""
    if labels < asked:
        print(f"warning: {stage} (seed {seed}): {labels} of the {asked} labels asked: {budget}={steps} steps ended "
              "the collection first", file=sys.stderr)


def seed_config(cfg: DictConfig, seed: int) -> DictConfig:
    """cfg for one training seed: `seed` set (read-only)."""
    one = OmegaConf.merge(cfg, {"seed": int(seed)})
    OmegaConf.set_readonly(one, True)
    return one


def _jobs(n: int) -> int:
    text = os.environ.get(JOBS_ENV, "").strip() or "0"
    if not re.fullmatch(r"[0-9]+", text):
        raise ConfigError(f"{JOBS_ENV} must be a whole number of worker processes (0: one per core), got {text!r}")
    wanted = int(text)
    return max(1, min(n, wanted or os.cpu_count() or 1))


def _one_seed(fn: StageFn, cfg: DictConfig, layout: Layout, kwargs: dict, show_progress: bool, seed: int) -> dict:
    ctx = StageContext(seed_config(cfg, seed), layout.for_seed(seed), show_progress=show_progress)
    start = time.perf_counter()
    # One BLAS/OpenMP thread per seed: seeds already run one per core, and OpenBLAS's spinning
    # threads, two per worker on a shared machine, made a stage up to 7x slower (the risk stage:
    # 378 s against 50 s for the same seed); one thread also keeps the arithmetic independent
    # of the core count
    with threadpool_limits(limits=1):
        metrics = fn(ctx, **kwargs)
    return {"metrics": metrics, "series": ctx.series, "wall_time_s": time.perf_counter() - start}


def run_seeds(fn: StageFn, cfg: DictConfig, layout: Layout, kwargs: dict, *, show_progress: bool = True,
              jobs: int | None = None, stage: str | None = None) -> dict[int, dict]:
    """fn for every seed of cfg.protocol.seeds; {seed: {"metrics", "series", "wall_time_s"}} in seed order.
    Every seed's artifacts land together once all succeeded; a failed seed leaves all as they were
    (pipeline.base.workers)."""
    seeds = [int(s) for s in cfg.protocol.seeds]
    jobs = _jobs(len(seeds)) if jobs is None else max(1, min(jobs, len(seeds)))
    if jobs == 1:
        return run_all(partial(_one_seed, fn, cfg, layout, kwargs, show_progress), seeds, jobs)
    # a bar per worker would interleave: where seeds run in parallel, one bar of seeds done (a terminal only)
    from tqdm import tqdm

    with tqdm(total=len(seeds), desc=f"{stage or 'stage'}: seeds ({jobs} at a time)", unit="seed", leave=False,
              dynamic_ncols=True, file=sys.stderr, disable=True if not show_progress else None) as bar:
        return run_all(partial(_one_seed, fn, cfg, layout, kwargs, False), seeds, jobs, done=lambda: bar.update(1))


def run_stages(
    stages: list[StageRun], cfg: DictConfig, layout: Layout, *, show_progress: bool = True, jobs: int | None = None,
    on_done: Callable[[str, dict], None] | None = None,
) -> dict[str, dict]:
    """Run stages one after another, each over every seed; each stage's metrics go to
    layout.metrics(stage id) as {"seed_<s>": metrics, ...} (plus "series" where it logged curves)."""
    results: dict[str, dict] = {}
    for sid, fn, kwargs in stages:
        start = time.perf_counter()
        if getattr(fn, "across_seeds", False):  # one run over every seed's artifacts (the report)
            ctx = StageContext(cfg, layout, show_progress=show_progress)
            with staged() as pairs:  # its files land together, or none where it fails
                metrics = fn(ctx, **kwargs)
            commit(pairs)
            write_json(layout.metrics(sid), metrics)
            write_json(layout.timings(sid), {"wall_time_s": round(time.perf_counter() - start, 3)})
            results[sid] = metrics
            if on_done is not None:
                on_done(sid, metrics)
            continue
        per_seed = run_seeds(fn, cfg, layout, kwargs, show_progress=show_progress, jobs=jobs, stage=sid)
        metrics = {f"seed_{s}": r["metrics"] for s, r in per_seed.items()}
        series = {f"seed_{s}": r["series"] for s, r in per_seed.items() if r["series"]}
        write_json(layout.metrics(sid), {**metrics, **({"series": series} if series else {})})
        write_json(layout.timings(sid), {"wall_time_s": round(time.perf_counter() - start, 3),
                                         "per_seed_s": {f"seed_{s}": round(r["wall_time_s"], 3) for s, r in per_seed.items()}})
        results[sid] = metrics
        if on_done is not None:
            on_done(sid, metrics)
    return results


def run_stage(
    name: str, fn: StageFn, argv: list[str] | None = None, *,
    takes: tuple[str, ...] = (), optional: tuple[str, ...] = (),
) -> dict:
    """The command line of a stage: `python -m pipeline.<name> [method=M] [epoch=I] [key=value ...]`.

    Reads params.yaml (the composition DVC tracks) with the overrides, runs the stage for
    every seed into outputs/ and ends with one summary line; bad input ends the command with
    its message and exit status 2, before any work."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        stage_args, overrides = parse_stage_args(name, argv, takes, optional)
        cfg = load_params(overrides=overrides)
        check_stage_args(cfg, stage_args)
        check_dag(cfg)
    except HgdError as exc:
        fail(exc)
    sid = stage_id(name, stage_args.get("method"), stage_args.get("epoch"))
    return run_guarded([(sid, fn, stage_args)], cfg, Layout(ROOT / "outputs"))[sid]


#: settings a stage's command line cannot take: each would be ignored or would write a partial DAG output
REFUSED_OVERRIDES = {
    "seed": "a stage runs every training seed of params.yaml's protocol.seeds, each with its own seed",
    "protocol.seeds": ("a stage writes every seed of params.yaml into the DVC outputs and their metrics: choose "
                       "the seeds with `python -m pipeline.params protocol.seeds=[...]`, then `dvc repro`"),
    "method.name": "the stage's method is its method=... argument",
}


def parse_stage_args(name: str, argv: list[str], takes: tuple[str, ...], optional: tuple[str, ...]
                     ) -> tuple[dict[str, Any], list[str]]:
    stage_args: dict[str, Any] = {}
    overrides = []
    seen: set[str] = set()
    for arg in argv:
        key, _, value = arg.partition("=")
        bare = key.lstrip("+~")
        if bare in seen:
            raise HgdError(f"{bare} is given twice: give each argument and setting once")
        seen.add(bare)
        if bare in REFUSED_OVERRIDES:
            raise HgdError(f"{arg}: {REFUSED_OVERRIDES[bare]}")
        if key in takes or key in optional:
            if key == "epoch" and not value.isdigit():
                raise HgdError(f"epoch must be a non-negative integer, got {value!r}")
            stage_args[key] = int(value) if key == "epoch" else value
        else:
            overrides.append(arg)
    missing = [k for k in takes if k not in stage_args]
    if missing:
        raise HgdError(f"pipeline.{name} needs {' '.join(f'{k}=...' for k in missing)}")
    if "method" in stage_args:
        overrides.append(f"method.name={stage_args['method']}")
    return stage_args, overrides


def check_stage_args(cfg: DictConfig, stage_args: dict[str, Any]) -> None:
    """An epoch outside the protocol's 1..K (0 for the initial training) is refused before any work."""
    epoch = stage_args.get("epoch")
    if epoch is not None and epoch > cfg.protocol.epochs:
        raise HgdError(f"epoch={epoch} lies outside the protocol: protocol.epochs is {cfg.protocol.epochs}")


def check_dag(cfg: DictConfig, path: Path = DVC_FILE) -> None:
    """The DVC files (the root dvc.yaml at `path`, each method's under pipeline/dags/ beside it) must hold the
    stage table's stages for the config's methods and epochs, each in its file: a params.yaml edited by hand
    (or an override) to another structure is refused, naming the regeneration."""
    if not path.exists():
        return
    root = path.parent
    wanted: dict[Path, set[str]] = {root / "dvc.yaml": set()}
    for stage, item in plan(tuple(cfg.protocol.methods), cfg.protocol.epochs):
        wanted.setdefault(root / dvc_file(item), set()).add(stage.stage_id(item))
    found = {dag: _stage_names(dag) for dag in [*wanted, *sorted((root / DAGS).glob("*/dvc.yaml"))]}
    stale = sorted(relative(dag) for dag, names in found.items() if names != wanted.get(dag, set()))
    if stale:
        raise ConfigError(f"stale DVC files ({', '.join(stale)}): their stages are not those of protocol.epochs="
                          f"{cfg.protocol.epochs} and protocol.methods={list(cfg.protocol.methods)}; regenerate them with "
                          "`python -m pipeline.params [overrides]`")


def _stage_names(path: Path) -> set[str] | None:
    """The stage names of a DVC file (None where it is missing)."""
    if not path.exists():
        return None
    try:
        return set((yaml.load(path.read_bytes(), Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader)) or {})
                   .get("stages") or {})
    except (OSError, yaml.YAMLError, AttributeError) as exc:
        raise ConfigError(f"{path} is not a readable DAG ({' '.join(str(exc).split())}): regenerate it with "
                          "`python -m pipeline.params [overrides]`") from None


def run_guarded(stages: list[StageRun], cfg: DictConfig, layout: Layout, *,
                show_progress: bool = True) -> dict[str, dict]:
    """run_stages, each stage ending with its summary line; an HgdError ends the command with exit 2."""
    try:
        return run_stages(stages, cfg, layout, show_progress=show_progress,
                          on_done=lambda sid, metrics: print(summary_line(sid, metrics), flush=True))
    except HgdError as exc:
        fail(exc)


def summary_line(sid: str, metrics: dict) -> str:
    """The one-line summary a stage ends with: its scalar metrics, as mean over seeds."""
    seeds = [m for k, m in metrics.items() if k.startswith("seed_")] or [metrics]
    keys = [k for k, v in (seeds[0] if seeds else {}).items() if _scalar(v)]
    parts = []
    for k in keys:
        values = [m[k] for m in seeds if _scalar(m.get(k))]
        if values:
            mean = sum(values) / len(values)
            parts.append(f"{k}={_short(mean)}")
    per_seed = any(k.startswith("seed_") for k in metrics)
    head = f"{sid} ({len(seeds)} seed{'s' * (len(seeds) != 1)}, means)" if per_seed else sid
    return f"{head}: " + ", ".join(parts)


def _scalar(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v == v


def _short(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def relative(path: Path) -> str:
    try:
        return str(path.relative_to(ROOT))
    except ValueError:
        return str(path)
