"""The condition study: where do the paper's claims hold? (python -m pipeline.study [spec=FILE] [only=a,b] [jobs=N])

The study spec (conf/study/default.yaml) lists two-level factors, a design (full or half
factorial) and extra conditions. Each condition is the main job's configuration with its
overrides, run for its methods (default: all three) over the spec's seeds, in process, into
outputs/study/<condition>/ with the same stages, report and claims as the main job. Conditions
run `jobs` at a time (default 2, one per core; each runs its seeds one after another).

Resumable: a finished condition leaves outputs/study/<condition>/done.json (its overrides and
the hash of its config and of the hgd sources) and is not recomputed; an interrupted one (same
hash, fingerprint.json) resumes after its last finished stage. Every condition is
composed before any work, so a bad key or an empty list stops the study naming the condition.
At the end outputs/study/study.json (per condition: overrides, per-method final figures with
intervals and per-seed values, learning curves, claims), study.md (conditions x claims) and
study.png (final rates per condition) are written.
"""

from __future__ import annotations

import hashlib
import io
import itertools
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from functools import cache
from multiprocessing import get_context
from pathlib import Path

import yaml
from omegaconf import DictConfig, OmegaConf

from hgd.algorithms.methods import PAPER_METHODS, method
from hgd.errors import ConfigError, HgdError
from hgd.evaluation.claims import CLAIMS
from hgd.evaluation.effects import (
    EFFECT_RULE,
    best_other_difference,
    claim_counts,
    main_effects,
)
from hgd.evaluation.stats import VERDICTS, verdict_word
from pipeline import config as C
from pipeline.yaml_bounds import check_yaml_size
from pipeline.atomic import write_bytes, write_json, write_text
from pipeline.common import fail, run_stages
from pipeline.job import job_stages
from pipeline.layout import Layout
from pipeline.report_study import BEST_OTHER, effect_cell

SPEC = C.CONF_DIR / "study" / "default.yaml"
OUT = C.ROOT / "outputs" / "study"
PAPER = tuple(reversed(PAPER_METHODS))  # HG-DAgger first: it is compared with the best of the others


def conditions(spec: dict) -> list[dict]:
    """[{name, overrides, methods}] of the spec's design and extras (names unique)."""
    if not isinstance(spec, dict) or not isinstance(spec.get("factors", {}), dict):
        raise ConfigError("study spec: expected a mapping with `factors`")
    factors = spec.get("factors") or {}
    for f, levels in factors.items():
        if not isinstance(levels, dict) or len(levels) != 2:
            raise ConfigError(f"study factor {f!r}: needs exactly two levels (name: [overrides])")
    design = spec.get("design", "full")
    if design not in ("full", "half"):
        raise ConfigError(f"study design must be full or half, got {design!r}")
    base = list(spec.get("base") or [])
    out = []
    names = list(factors)
    for combo in itertools.product((0, 1), repeat=len(names)) if names else ():
        if design == "half" and names and sum(combo[:-1]) % 2 != combo[-1]:
            continue
        levels = [list(factors[f])[k] for f, k in zip(names, combo)]
        overrides = base + [o for f, lv in zip(names, levels) for o in factors[f][lv]]
        out.append({"name": "-".join(levels), "overrides": overrides, "methods": list(PAPER_METHODS),
                    "levels": dict(zip(names, levels))})
    for extra in spec.get("extra") or []:
        if not isinstance(extra, dict) or "name" not in extra:
            raise ConfigError(f"study extra condition {extra!r}: needs a name")
        out.append({"name": str(extra["name"]), "overrides": base + list(extra.get("overrides") or []),
                    "methods": list(extra.get("methods") or PAPER_METHODS), "levels": {}})
    if not out:
        raise ConfigError("the study has no condition: give factors or extra conditions")
    seen = [c["name"] for c in out]
    twice = sorted({n for n in seen if seen.count(n) > 1})
    if twice:
        raise ConfigError(f"study conditions named twice: {', '.join(twice)}")
    return out


def compose_condition(cond: dict, seeds: list[int]) -> DictConfig:
    """The condition's validated config; a bad override stops the study naming the condition."""
    try:
        for m in cond["methods"]:
            method(m)
        return C.compose([*cond["overrides"], f"protocol.seeds=[{','.join(map(str, seeds))}]", "tracking.enabled=false"])
    except HgdError as exc:
        raise ConfigError(f"study condition {cond['name']!r}: {exc}") from None


@cache
def _library_digest() -> str:
    """sha256 of the hgd library's sources: a condition computed by another version of the library
    is not finished (the pipeline/ glue that writes its files is not part of it). Read once per
    process: the sources do not change during a study."""
    digest = hashlib.sha256()
    for path in sorted((C.ROOT / "hgd").rglob("*.py")):
        digest.update(path.relative_to(C.ROOT).as_posix().encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def _fingerprint(cfg: DictConfig, cond: dict) -> str:
    text = OmegaConf.to_yaml(cfg, resolve=True) + json.dumps(cond["methods"]) + _library_digest()
    return hashlib.sha256(text.encode()).hexdigest()


def run_condition(cond: dict, cfg: DictConfig, root: Path) -> dict:
    """Every stage of the condition's methods into root/<name>; its results.json (report stage)."""
    folder = root / cond["name"]
    done, started = folder / "done.json", folder / "fingerprint.json"
    fingerprint = _fingerprint(cfg, cond)
    if done.exists() and json.loads(done.read_text()).get("fingerprint") == fingerprint:
        return json.loads((folder / "report" / "results.json").read_text())
    layout, stages = Layout(folder), job_stages(cfg, tuple(cond["methods"]))
    if started.exists() and json.loads(started.read_text()).get("fingerprint") == fingerprint:
        # an interrupted condition of the same config: a stage whose metrics file exists finished
        # (a stage writes it last, atomically, after its artifacts); the report always reruns
        stages = [s for s in stages if s[0] == "report" or not layout.metrics(s[0]).exists()]
    else:
        write_json(started, {"name": cond["name"], "fingerprint": fingerprint})
    try:
        run_stages(stages, cfg, layout, show_progress=False, jobs=1)
    except HgdError as exc:  # e.g. a P that leaves the expert's own driving outside: name the condition
        raise ConfigError(f"study condition {cond['name']!r}: {exc}") from None
    write_json(done, {"name": cond["name"], "overrides": cond["overrides"], "fingerprint": fingerprint})
    print(f"study: condition {cond['name']} done", flush=True)
    return json.loads((folder / "report" / "results.json").read_text())


def finished_results(cond: dict, cfg: DictConfig, root: Path) -> dict:
    """A finished condition's results.json (its report/ folder, or the committed copy beside done.json)."""
    folder = root / cond["name"]
    for path in (folder / "report" / "results.json", folder / "results.json"):
        if path.exists() and (folder / "done.json").exists():
            if json.loads((folder / "done.json").read_text()).get("fingerprint") != _fingerprint(cfg, cond):
                print(f"study: condition {cond['name']} was run under another config or library version than today's", flush=True)
            return json.loads(path.read_text())
    raise ConfigError(f"study condition {cond['name']!r} has not finished (no {folder / 'done.json'} and results.json): "
                      "run the study without summarise=true")


def summary_entry(cond: dict, results: dict) -> dict:
    return {
        "name": cond["name"],
        "overrides": cond["overrides"],
        "levels": cond["levels"],
        "methods": {m: {"final": d["final"], "learning_curve": d["learning_curve"], "training": d.get("training")}
                    for m, d in results["methods"].items()},
        "claims": results.get("claims", {}),
        "world": results.get("world"),  # expert_outside_p, P's fitted limits, S's numbers (pipeline.results)
        "safety": results.get("safety"),
        "tau": results.get("tau"),
        "git_commit": results.get("git_commit"),  # the code that computed it (its report stage's HEAD)
    }


def main(argv: list[str] | None = None) -> dict:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = dict(a.split("=", 1) for a in argv if "=" in a)
    try:
        unknown = sorted(set(args) - {"spec", "only", "jobs", "out", "summarise"})
        if unknown or any("=" not in a for a in argv) or args.get("summarise", "false") not in ("true", "false"):
            raise ConfigError(f"pipeline.study takes spec=FILE only=a,b jobs=N out=DIR summarise=true|false, got {' '.join(argv)}")
        path = Path(args.get("spec", SPEC))
        if not path.exists():
            raise ConfigError(f"study spec {path} not found")
        try:
            text = path.read_text()
            check_yaml_size(text)  # an alias bomb or a huge file is refused before it is built
            spec = yaml.safe_load(text)
        except (yaml.YAMLError, UnicodeDecodeError) as exc:
            raise ConfigError(f"study spec {path}: not valid YAML ({exc})") from None
        seeds = list((spec or {}).get("seeds") or [])
        if not seeds:
            raise ConfigError(f"study spec {path}: `seeds` must list at least one training seed")
        conds = conditions(spec)
        if "only" in args:
            wanted = args["only"].split(",")
            missing = sorted(set(wanted) - {c["name"] for c in conds})
            if missing:
                raise ConfigError(f"unknown study condition(s) {', '.join(missing)} (known: {', '.join(c['name'] for c in conds)})")
            conds = [c for c in conds if c["name"] in wanted]
        cfgs = [compose_condition(c, seeds) for c in conds]  # every condition composes before any work
        jobs = int(args.get("jobs", 2))
    except (HgdError, ValueError) as exc:
        fail(exc)
    root = Path(args.get("out", OUT))
    print(f"study: {len(conds)} conditions x seeds {seeds}, {jobs} at a time, into {root}", flush=True)
    try:
        if args.get("summarise") == "true":  # no training: the summary of the finished conditions
            results = [finished_results(c, cfg, root) for c, cfg in zip(conds, cfgs)]
        elif jobs > 1:
            with ProcessPoolExecutor(jobs, mp_context=get_context("fork")) as pool:
                results = list(pool.map(run_condition, conds, cfgs, [root] * len(conds)))
        else:
            results = [run_condition(c, cfg, root) for c, cfg in zip(conds, cfgs)]
    except HgdError as exc:
        fail(exc)
    spec_name = str(path.resolve().relative_to(C.ROOT)) if path.resolve().is_relative_to(C.ROOT) else str(path)
    study = {"seeds": seeds, "spec": spec_name, "conditions": [summary_entry(c, r) for c, r in zip(conds, results)]}
    study["effects"] = effects(study, {f: list(levels) for f, levels in (spec.get("factors") or {}).items()})
    write_json(root / "study.json", study)
    write_text(root / "study.md", render(study))
    write_bytes(root / "study.png", figure(study))
    print(render(study))
    return study


def _per_seed(entry: dict | None, n: int) -> list:
    return list(entry["per_seed"]) if isinstance(entry, dict) and entry.get("per_seed") else [None] * n


def effects(study: dict, factors: dict[str, list[str]]) -> dict:
    """Main effects (hgd.evaluation.effects) over the factorial conditions: each paper method's final
    collision rate, departure rate and progress, HG-DAgger's labels gathered, and HG-DAgger − the
    other method with the lower mean collision rate, paired per seed; claim counts per level."""
    design = [c for c in study["conditions"] if c.get("levels")]
    if not design or not factors:
        return {}
    n = len(study["seeds"])
    series: dict[str, list] = {}
    for m in PAPER:
        for key in ("collision_rate", "departure_rate", "progress"):
            series[f"{m}.{key}"] = [_per_seed(c["methods"].get(m, {}).get("final", {}).get(key), n) for c in design]
    series["hgdagger.labels"] = [_per_seed((c["methods"].get("hgdagger", {}).get("training") or {}).get("labels"), n)
                                 for c in design]
    best = [best_other_difference(_per_seed(c["methods"]["hgdagger"]["final"]["collision_rate"], n),
                                  {m: _per_seed(c["methods"][m]["final"]["collision_rate"], n) for m in PAPER[1:]})
            for c in design]
    series[BEST_OTHER] = [d for _, d in best]
    levels = [c["levels"] for c in design]
    return {"rule": EFFECT_RULE, "factors": [[f, list(pair)] for f, pair in factors.items()],  # a list: keeps the order
            "conditions": [c["name"] for c in design],
            "best_other": {c["name"]: b for c, (b, _) in zip(design, best)},
            "quantities": {q: main_effects(levels, v, factors) for q, v in series.items()},
            "claims": claim_counts(levels, [{k: c["claims"].get(k, {}) for k in CLAIMS} for c in design],
                                   factors, CLAIMS)}


def render_effects(fx: dict) -> list[str]:
    """study.md's "Main effects" and "Claims by factor level" tables (nothing without a factorial design)."""
    if not fx:
        return []
    factors = dict(fx["factors"])
    lines = ["## Main effects", "", f"{fx['rule']} Over the {len(fx['conditions'])} factorial conditions; "
             "the best other method is the one with the lower mean collision rate in the condition.", "",
             "| quantity | " + " | ".join(f"{f}: {hi} − {lo}" for f, (lo, hi) in factors.items()) + " |",
             "|---|" + "---|" * len(factors)]
    lines += [f"| {q} | " + " | ".join(effect_cell(per[f]) for f in factors) + " |" for q, per in fx["quantities"].items()]
    lines += ["", "## Claims by factor level", "", "Conditions where the claim holds / fails / is equivalent / is "
              "undecided.", "",
              "| factor = level | " + " | ".join(CLAIMS) + " |", "|---|" + "---|" * len(CLAIMS)]
    for f, per_level in fx["claims"].items():
        for lv, counts in per_level.items():
            lines.append(f"| {f} = {lv} | " + " | ".join(
                "/".join(str(counts[k].get(w, 0)) for w in VERDICTS) for k in CLAIMS) + " |")
    return lines + [""]


def render(study: dict) -> str:
    lines = ["# Where the claims hold", "",
             f"Each condition: the main job's configuration with its overrides, every method over training seeds "
             f"{', '.join(map(str, study['seeds']))}; verdicts by the report's rule (95 % intervals of paired per-seed "
             "differences). Final rates are means over seeds.", "",
             "| condition | " + " | ".join(CLAIMS) + " | HG-DAgger coll./m | DAgger coll./m | BC coll./m | "
             "HG-DAgger progress | BC lane-line share | expert outside P |", "|---|" + "---|" * (len(CLAIMS) + 6)]
    for c in study["conditions"]:
        cells = [verdict_word(c["claims"].get(k, {})) for k in CLAIMS]
        rates = [_mean(c, m, "collision_rate") for m in ("hgdagger", "dagger", "bc")]
        outside = ((c.get("world") or {}).get("expert_outside_p") or {}).get("mean")
        lines.append(f"| {c['name']} | " + " | ".join(cells) + " | " + " | ".join(rates) + f" | "
                     f"{_mean(c, 'hgdagger', 'progress')} | {_mean(c, 'bc', 'lane_line_share')} | "
                     f"{'–' if outside is None else f'{outside:.2%}'} |")
    lines += ["", *render_effects(study.get("effects") or {}), "Overrides per condition:", ""]
    lines += [f"- **{c['name']}**: `{' '.join(c['overrides']) or '(main job)'}`" for c in study["conditions"]]
    return "\n".join(lines) + "\n\n![final rates per condition](study.png)\n"


def _mean(cond: dict, m: str, key: str) -> str:
    entry = cond["methods"].get(m, {}).get("final", {}).get(key)
    mean = entry.get("mean") if isinstance(entry, dict) else None
    return "–" if mean is None else f"{mean:.2g}"


def figure(study: dict) -> bytes:
    from matplotlib.figure import Figure

    from hgd.evaluation.plots import METHOD_STYLE

    conds = study["conditions"]
    fig = Figure(figsize=(12, 1.2 + 0.32 * len(conds)), layout="constrained")
    axes = fig.subplots(1, 3, sharey=True)
    for ax, key in zip(axes, ("collision_rate", "departure_rate", "progress")):
        for k, m in enumerate(METHOD_STYLE):
            name, colour, marker = METHOD_STYLE[m]
            ys = [i + (k - 1) * 0.22 for i in range(len(conds))]
            xs, lo, hi = [], [], []
            for c in conds:
                e = c["methods"].get(m, {}).get("final", {}).get(key) or {}
                mean = e.get("mean")
                xs.append(float("nan") if mean is None else mean)
                ci = e.get("ci") or [mean, mean]
                lo.append(0 if mean is None or ci[0] is None else mean - ci[0])
                hi.append(0 if mean is None or ci[1] is None else ci[1] - mean)
            ax.errorbar(xs, ys, xerr=[lo, hi], fmt=marker, color=colour, label=name, capsize=2, markersize=4)
        ax.set_xlabel({"collision_rate": "collisions per metre", "departure_rate": "road departures per metre",
                       "progress": "fraction of the road completed"}[key])
        ax.grid(alpha=0.3)
    axes[0].set_yticks(range(len(conds)), [c["name"] for c in conds], fontsize="small")
    axes[0].invert_yaxis()
    axes[-1].legend(fontsize="small")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    return buffer.getvalue()


if __name__ == "__main__":
    main()
