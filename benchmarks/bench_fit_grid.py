"""The novice's fitting rule: converged fits over a grid of optimiser settings, and the rule's choice.

    python benchmarks/bench_fit_grid.py [--scratch /tmp/fitgrid] [--seeds 0 11] [--lr 3e-3 1e-2 3e-2]
        [--batch 512 2048] [--max-epochs 1000] [--patience 8] [--out benchmarks/results/fit_grid.json]
        [--data-overrides KEY=VALUE ...] [--only-data]
    python benchmarks/bench_fit_grid.py --cost [--repeats 3]   # one fit before and after the rule, medians

1. The datasets, for training seeds outside protocol.seeds: D_BC (the seed stage's) and the final D of
   each method of protocol.methods after protocol.epochs epochs, made by the pipeline's own stages in
   process (seed, permitted, N_1, then each method's critic/rollout/aggregate/train epochs; no evaluation)
   into SCRATCH/data, one worker (HGD_JOBS=1's); a rerun reuses them. `--data-overrides` go to that
   composition (e.g. the novice settings the datasets' novices were trained with).
2. Every setting of the grid (Adam, learning rate x batch size) fitted on every dataset with early stopping
   (patience, max_epochs a high guard), one torch thread, fits one at a time; each fit's converged
   validation MSE (mean of the members' best), epochs run, whether it stopped before the cap, and wall time
   are kept in SCRATCH/fits.json, so a rerun skips the fits done.
3. hgd.novice.selection.choose_setting's choice, and a markdown table; the raw grid as JSON (--out).

--cost: the cost of one fit on D_BC and on DAgger's final D (20,000 rows) of the first seed, BEFORE (the rule
issue 33 replaced: 60 epochs at lr 3e-3, batch 512) and after (EnsembleConfig's defaults), the two
alternating, `--repeats` times each: median wall seconds, epochs and validation MSE.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import subprocess
import time
from pathlib import Path

from hgd.novice.selection import TOLERANCE, choose_setting, loss_ratios
from hgd.protocol import train_novice, training_seed
from pipeline.base import config as C
from pipeline.runner import StageContext, run_stages, seed_config
from pipeline.base.layout import Layout
from pipeline.stages import TABLE, job_stages

ROOT = Path(__file__).resolve().parent.parent
BEFORE = {"max_epochs": 60, "learning_rate": 3e-3, "batch_size": 512}  # the fitting rule before issue 33
DATA_STAGES = ("seed", "permitted", "train", "critic", "rollout", "aggregate")  # what the final D needs


def compose(seeds: list[int], overrides: list[str]):
    return C.compose([f"protocol.seeds=[{','.join(map(str, seeds))}]", *overrides])


def datasets(cfg) -> list[tuple[str, str | None, int]]:
    """(name, owner, epoch) of every dataset: D_BC and each method's final D."""
    epochs = int(cfg.protocol.epochs)
    return [("D_BC", None, 0), *((m, m, epochs) for m in cfg.protocol.methods)]


def make_data(cfg, layout: Layout) -> None:
    """The seed stage, N_1 and every method's epochs up to its final D (not its final novice), where missing."""
    methods, epochs = tuple(cfg.protocol.methods), int(cfg.protocol.epochs)
    wanted = [layout.for_seed(s).dataset(o, e) for s in cfg.protocol.seeds for _, o, e in datasets(cfg)]
    if all(p.exists() for p in wanted):
        print(f"datasets: reusing {layout.root}", flush=True)
        return
    last_train = {f"train-{m}-{epochs}" for m in methods}  # N_{K+1}: nothing below reads it
    skip = tuple({s.name for s in TABLE} - set(DATA_STAGES))
    stages = [st for st in job_stages(methods, epochs, skip=skip) if st[0] not in last_train]
    start = time.perf_counter()
    done = run_stages(stages, cfg, layout, show_progress=False, jobs=1,
                      on_done=lambda sid, _: print(f"  {sid} ({time.perf_counter() - start:.0f} s)", flush=True))
    print(f"datasets: {len(done)} stages in {time.perf_counter() - start:.0f} s", flush=True)


def fit_key(lr: float, batch: int, seed: int, name: str) -> str:
    return f"lr={lr:g} batch={batch} seed={seed} {name}"


def run_grid(cfg, layout: Layout, args, cache: Path) -> list[dict]:
    fits = json.loads(cache.read_text()) if cache.exists() else {}
    base = dataclasses.replace(C.ensemble(cfg), max_epochs=args.max_epochs, patience=args.patience)
    world = C.world(cfg)
    out = []
    for seed in cfg.protocol.seeds:
        ctx = StageContext(seed_config(cfg, seed), layout.for_seed(seed), show_progress=False)
        for name, owner, epoch in datasets(cfg):
            data = None
            for lr in args.lr:
                for batch in args.batch:
                    key = fit_key(lr, batch, seed, name)
                    if key not in fits:
                        data = data if data is not None else ctx.dataset(owner, epoch)
                        config = dataclasses.replace(base, learning_rate=lr, batch_size=batch,
                                                     seed=training_seed(seed, owner, epoch))
                        _, report = train_novice(data, config, world=world)
                        fits[key] = {"lr": lr, "batch": batch, "seed": int(seed), "dataset": name,
                                     "rows": report.n_train + report.n_val,
                                     "val_mse": sum(report.best_val_loss) / len(report.best_val_loss),
                                     "epochs_run": report.epochs_run, "best_epoch": list(report.best_epoch),
                                     "stopped_early": report.stopped_early, "wall_s": round(report.wall_time_s, 2)}
                        cache.write_text(json.dumps(fits, indent=1))
                        f = fits[key]
                        print(f"  {key}: val {f['val_mse']:.4g}, {f['epochs_run']} epochs"
                              f"{'' if f['stopped_early'] else ' (cap)'}, {f['wall_s']:.1f} s", flush=True)
                    out.append(fits[key])
    return out


def setting_name(lr: float, batch: int) -> str:
    return f"lr {lr:g}, batch {batch}"


def dataset_key(fit: dict) -> str:
    return f"{fit['dataset']} seed {fit['seed']}"


def summarise(fits: list[dict], args) -> tuple[dict, str]:
    settings = [setting_name(lr, b) for lr in args.lr for b in args.batch]
    losses = {s: {} for s in settings}
    costs = dict.fromkeys(settings, 0.0)
    for f in fits:
        s = setting_name(f["lr"], f["batch"])
        losses[s][dataset_key(f)] = f["val_mse"]
        costs[s] += f["wall_s"]
    choice = choose_setting(losses, costs)
    ratios = loss_ratios(losses)
    names = list(dict.fromkeys(f["dataset"] for f in fits))
    head = ["setting", *(f"{n}: ratio, epochs" for n in names), "worst ratio", "stopped early", "time (s)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in settings:
        mine = [f for f in fits if setting_name(f["lr"], f["batch"]) == s]
        cells = [f"**{s}**" if s == choice.setting else s]
        for n in names:
            per = [f for f in mine if f["dataset"] == n]
            r = "/".join(f"{ratios[s][dataset_key(f)]:.3f}" for f in per)
            e = "/".join(f"{f['epochs_run']}{'' if f['stopped_early'] else '*'}" for f in per)
            cells.append(f"{r}, {e}")
        stopped = sum(f["stopped_early"] for f in mine)
        cells += [f"{max(ratios[s].values()):.3f}", f"{stopped}/{len(mine)}", f"{costs[s]:.0f}"]
        lines.append("| " + " | ".join(cells) + " |")
    best = {d: min(losses[s][d] for s in settings) for d in next(iter(losses.values()))}
    branch = ("within: the cheapest setting within 2 % of the best on every dataset" if choice.branch == "within"
              else "minimax: no setting is within 2 % on every dataset, so the smallest worst ratio")
    text = "\n".join([*lines, "",
                      f"Ratios: converged validation MSE / the grid's best on that dataset (seeds "
                      f"{'/'.join(map(str, args.seeds))}); epochs run (* = hit the {args.max_epochs}-epoch cap); "
                      "time: the setting's wall time over every dataset.",
                      "Best per dataset: " + ", ".join(f"{d} {v:.4g}" for d, v in best.items()),
                      f"Choice: {choice.setting} ({branch}; worst ratio {choice.worst_ratio:.3f}; "
                      f"settings within {TOLERANCE:.0%} everywhere: {list(choice.within) or 'none'})"])
    return {"setting": choice.setting, "branch": choice.branch, "worst_ratio": choice.worst_ratio,
            "cost_s": choice.cost, "within": list(choice.within), "best": best}, text


def fit_costs(cfg, layout: Layout, repeats: int) -> None:
    seed = int(cfg.protocol.seeds[0])
    ctx = StageContext(seed_config(cfg, seed), layout.for_seed(seed), show_progress=False)
    after = C.ensemble(cfg)
    rules = {"before": dataclasses.replace(after, **BEFORE), "after": after}
    print(f"after: lr {after.learning_rate:g}, batch {after.batch_size}, max_epochs {after.max_epochs}, "
          f"patience {after.patience}; seed {seed}; {repeats} fits each, alternating")
    print("| dataset | rows | rule | wall (s, median) | epochs | stopped early | val MSE |\n|---|---|---|---|---|---|---|")
    for name, owner, epoch in (("D_BC", None, 0), ("DAgger's final D", "dagger", int(cfg.protocol.epochs))):
        data = ctx.dataset(owner, epoch)
        runs: dict[str, list] = {r: [] for r in rules}
        for _ in range(repeats):
            for rule, config in rules.items():
                runs[rule].append(train_novice(data, dataclasses.replace(config, seed=training_seed(seed, owner, epoch)),
                                               world=C.world(cfg))[1])
        for rule, reports in runs.items():
            r = reports[0]
            print(f"| {name} | {r.n_train + r.n_val:,} | {rule} | {statistics.median(x.wall_time_s for x in reports):.2f} "
                  f"| {r.epochs_run} | {r.stopped_early} | {sum(r.best_val_loss) / len(r.best_val_loss):.4g} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scratch", type=Path, default=Path("/tmp/fitgrid"))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 11])
    parser.add_argument("--lr", type=float, nargs="+", default=[3e-3, 1e-2, 3e-2])
    parser.add_argument("--batch", type=int, nargs="+", default=[512, 2048])
    parser.add_argument("--max-epochs", type=int, default=1000)
    parser.add_argument("--patience", type=int, default=8)
    parser.add_argument("--data-overrides", nargs="*", default=[])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "fit_grid.json")
    parser.add_argument("--only-data", action="store_true", help="make the datasets and stop")
    parser.add_argument("--cost", action="store_true", help="one fit before and after the rule, medians")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    os.environ.setdefault("HGD_JOBS", "1")
    cfg = compose(args.seeds, args.data_overrides)
    overlap = set(args.seeds) & set(C.compose().protocol.seeds)
    if overlap:
        parser.error(f"seeds {sorted(overlap)} are protocol.seeds: the rule is picked on other seeds")
    layout = Layout(args.scratch / "data")
    make_data(cfg, layout)
    if args.only_data:
        return
    if args.cost:
        fit_costs(cfg, layout, args.repeats)
        return
    fits = run_grid(cfg, layout, args, args.scratch / "fits.json")
    choice, table = summarise(fits, args)
    print(table)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({
        "commit": commit, "machine": f"{platform.machine()}, {os.cpu_count()} CPU(s), one torch thread",
        "seeds": args.seeds, "max_epochs": args.max_epochs, "patience": args.patience,
        "data_novice": dict(cfg.novice), "data_overrides": args.data_overrides,
        "grid": {"lr": args.lr, "batch": args.batch}, "choice": choice, "table": table, "fits": fits,
    }, indent=1, default=list) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
