"""The report's "Where the claims hold" tables, drawn from the condition study's outputs/study/study.json.

`study_section(path)` returns markdown lines: claim verdict counts over the factorial conditions,
the main effects of the key quantities (pipeline.study, hgd.evaluation.effects), and where DAgger's
instability (R5) appears. A missing or unreadable study file gives a line saying how to produce it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

from hgd.algorithms.methods import BC, DAGGER, HGDAGGER
from hgd.evaluation.claims import CLAIMS
from hgd.evaluation.stats import CLAIM_VERDICTS, verdict_word
from hgd.novice.config import STD_FLOOR
from pipeline.base.config import ROOT
from pipeline.reporting.markdown import seed_range
from pipeline.reporting.overlap import named, overlap, reproduces_main, same_sources, sources

STUDY_JSON = ROOT / "outputs" / "study" / "study.json"
BEST_OTHER = f"{HGDAGGER} - best other collision_rate"
KEY = ((f"{HGDAGGER}.collision_rate", "HG-DAgger collisions /m"), (f"{HGDAGGER}.progress", "HG-DAgger progress"),
       (f"{HGDAGGER}.labels", "HG-DAgger labels gathered"), (BEST_OTHER, "HG-DAgger − best other, collisions /m"),
       (f"{DAGGER}.progress", "DAgger progress"), (f"{BC}.progress", "BC progress"))
# DAgger's final progress in the committed study at this commit, before input_scale (when a feature
# constant in D was divided by STD_FLOOR): outputs/study/study.json there, read by _r5 below
BEFORE_FIX = {"commit": "bd11c5d", "split": (0.35, 0.89), "r5": (0.02, 0.19)}
MAIN_SCHEDULE = "exponential"  # conf/config.yaml's `schedule:` default, the paper's (a test keeps them one)
HOW = ("`python -m pipeline.study` (every condition of conf/study/default.yaml; resumable), or "
       "`python -m pipeline.study summarise=true` to rebuild the summary from finished conditions")


def study_section(path: Path = STUDY_JSON, main: dict | None = None) -> list[str]:
    """Markdown lines of the study's tables (see the module doc); ``main``: the main job's results.json
    content, whose commit and methods the study's are set beside."""
    try:
        study = json.loads(Path(path).read_text())
        conds = [c for c in study["conditions"] if c.get("levels")]
    except FileNotFoundError:
        return [f"*No condition study:* `{_name(path)}` is missing; produce it with {HOW}.", ""]
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        return [f"*The condition study could not be read* (`{_name(path)}`: {exc}); produce it again with {HOW}.", ""]
    if not conds:  # e.g. only its main conditions have run at today's science: those, beside the main job
        return [f"*The condition study in `{_name(path)}` has no factorial condition yet* (it holds "
                f"{', '.join(c.get('name', '?') for c in study.get('conditions', [])) or 'none'}); produce the rest "
                f"with {HOW}.", "", *overlap(study, main)]
    lines = [provenance(study, conds, path, main), "", *overlap(study, main)]
    if study.get("designs"):
        lines += [designs_text(study["designs"]), ""]
    words = {k: [verdict_word((c.get("claims") or {}).get(k, {})) for c in conds] for k in CLAIMS}
    # a claim's verdict is holds / fails / undecided; an older study's "equivalent" claims get their own column
    columns = (*CLAIM_VERDICTS, *sorted({w for ws in words.values() for w in ws} - set(CLAIM_VERDICTS)))
    lines += ["| claim | " + " | ".join(columns) + " |", "|---|" + "---|" * len(columns)]
    lines += [f"| {k} | " + " | ".join(str(words[k].count(w)) for w in columns) + " |" for k in CLAIMS]
    fx = study.get("effects") or {}
    if fx.get("quantities"):
        factors = dict(fx["factors"])  # [[factor, [low, high]], ...] in the spec's order
        lines += ["", "Main effects (second level − first, 95 % interval; **bold**: the interval excludes 0). "
                  + fx.get("rule", ""), "",
                  "| quantity | " + " | ".join(f"{f}: {hi} − {lo}" for f, (lo, hi) in factors.items()) + " |",
                  "|---|" + "---|" * len(factors)]
        lines += [f"| {label} | " + " | ".join(effect_cell(fx["quantities"][q].get(f, {})) for f in factors) + " |"
                  for q, label in KEY if q in fx["quantities"]]
    lines += ["", _r5(study), ""]
    return lines


def condition(name: str, path: Path = STUDY_JSON, main: Mapping | None = None) -> dict | None:
    """The study's condition called ``name`` (e.g. "main-ideal"), or None where the study or it is missing;
    with its hgd_sha256 (its own results', else the study's: every condition of a summary finished at it)
    and, given the main job's results.json (``main``), whether the study's `main` reproduces it
    (`reproduces_main`: True, False or None); the study's `seeds`, and its `main` condition (`human`)."""
    try:
        study = json.loads(Path(path).read_text())
        found = named(study, name)
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    if found is None:
        return None
    return {**found, "hgd_sha256": sources(found) or sources(study), "reproduces_main": reproduces_main(study, main),
            "seeds": study.get("seeds"), "human": named(study, "main")}


def provenance(study: dict, conds: list[dict], path: Path, main: dict | None) -> str:
    """What the study ran, read from study.json: its conditions, seeds, commit(s), hgd sources' hash, methods
    and factors, and whether it is the main job's science (``main``: its results.json): the same hgd
    sources and its condition `main` reproducing the main job's per-seed figures (pipeline.reporting.overlap)."""
    commits = sorted({str(c["git_commit"])[:7] for c in study["conditions"] if c.get("git_commit")})
    methods = sorted({m for c in study["conditions"] for m in (c.get("methods") or {})})
    factors = list(dict.fromkeys(f for c in conds for f in (c.get("levels") or {})))
    hashed = sources(study)
    text = (f"From `{_name(path)}`: {len(conds)} factorial conditions over training seeds "
            f"{', '.join(map(str, study.get('seeds', [])))}, computed at commit {', '.join(commits) or 'unknown'}"
            f"{f' (hgd sources sha256 {hashed[:12]})' if hashed else ''}, for {', '.join(methods)}, over the factors "
            f"{', '.join(factors)}.")
    if main is None:
        return text
    main_commit, ran = str(main.get("git_commit") or "")[:7], ", ".join(commits) or "unknown"
    other_commit = bool(main_commit) and commits != [main_commit]
    same, reproduced = same_sources(study, main), reproduces_main(study, main)
    differs = []
    if same is False:
        differs.append(f"its hgd sources (sha256 {hashed[:12]}) are not this main job's ({sources(main)[:12]}): it "
                       f"ran at commit {ran}, this report's main job at {main_commit or 'unknown'}, so every science "
                       "change between them is absent from it")
    elif same is None and other_commit:  # a file without the hash: the commits decide
        differs.append(f"it ran at commit {ran}, this report's main job at {main_commit}, so every science change "
                       "between them is absent from it")
    if reproduced is False:
        differs.append("its condition `main` does not give the main job's per-seed figures (below): other code or "
                       "another config")
    elif same and not differs:
        checked = (", and its condition `main` gives the main job's per-seed figures (below)" if reproduced else
                   "; the stage code and config are not in that hash, and no condition `main` at a shared seed "
                   "checks them")
        several = (f" (its conditions ran at {len(commits)} commits: `main` checks the stage code of its own only)"
                   if reproduced and len(commits) > 1 else "")
        text += (f" It and this main job were computed by the same hgd sources{checked}{several}"
                 f"{f'; this report ran at commit {main_commit}' if other_commit else ''}.")
    if differs:
        text += (" **It is not this report's science:** " + "; ".join(differs) + ". Read its tables as that "
                 "commit's findings, not as this report's.")
    missing = [m for m in main.get("methods", {}) if m not in methods]
    return text + (f" It did not run {', '.join(missing)}, which this main job ran." if missing else "")


def _r5(study: dict) -> str:
    """DAgger's progress with random evaluation starts and lane-centre training starts against the
    other conditions (the split an older study found), its lowest conditions, and what is known of why
    it was lower there."""
    def progress(c: dict) -> float | None:
        return ((c["methods"].get(DAGGER) or {}).get("final", {}).get("progress") or {}).get("mean")

    split: dict[bool, list[float]] = {True: [], False: []}
    for c in study["conditions"]:
        lv, p = c.get("levels") or {}, progress(c)
        if p is not None and {"eval_starts", "train_starts"} <= set(lv):
            split[lv["eval_starts"] == "random" and lv["train_starts"] == "nominal"].append(p)
    extra = [p for c in study["conditions"] if _other_schedule(c) and (p := progress(c)) is not None]
    if not split[True] or not split[False]:
        return "**R5 (DAgger's instability):** the study has no condition that separates it."
    text = (f"**R5 (DAgger's instability):** DAgger's final progress averages {_mean(split[True])} in the "
            f"{len(split[True])} conditions with random evaluation starts and lane-centre training starts, against "
            f"{_mean(split[False])} in the other {len(split[False])}")
    if extra:
        text += f"; under the other β schedules and experts (R5 conditions) it is {min(extra):.2f}–{max(extra):.2f}"
    ranked = sorted((p, c["name"]) for c in study["conditions"] if c.get("levels") and (p := progress(c)) is not None)
    text += (". Its lowest factorial conditions are " + " and ".join(f"{n} ({p:.2f})" for p, n in ranked[:2])
             + ", and the main effects above, not this split, say which factors lower it")
    before = BEFORE_FIX
    return text + (f". Mechanism, found with `python benchmarks/diagnose_dagger.py starts DIR` on the study at "
                   f"commit {before['commit']}: lane-centre training rollouts all run at one speed, so the speed "
                   "feature of D was constant; the novice divided it by the std floor "
                   f"({STD_FLOOR:g}) and, from a random start in S at another speed, read hundreds of standard "
                   "deviations through first-layer weights that were never trained, and its steering swung with "
                   "it. That was a defect of our novice, not of DAgger: every feature is now scaled by its physical "
                   "range in the world, not by its spread in D (`hgd.world.observation.feature_ranges`). Before the "
                   "first fix (a floor that stopped it reading a feature constant in D) the same split was "
                   f"{before['split'][0]:.2f} against {before['split'][1]:.2f}, and "
                   f"{before['r5'][0]:.2f}–{before['r5'][1]:.2f} in the R5 conditions; the main effects above give "
                   "DAgger's progress by factor at the study's own commit; what remains of the gap is not diagnosed. "
                   "Label degradation under shared control was ruled out separately (the same script's default mode).")


def _other_schedule(cond: dict) -> bool:
    """An R5 condition: an extra one whose overrides set DAgger's β schedule (`schedule=…`, `+schedule=…`,
    `methods.dagger.schedule.…=…`) to other than the main job's (`main` and `main-ideal` set none)."""
    def key_value(override: str) -> tuple[str, str]:
        key, _, value = str(override).lstrip("+").partition("=")
        return key.split("@")[0], value

    def other(key: str, value: str) -> bool:
        if key == "schedule" or key == "methods.dagger.schedule.kind":
            return value != MAIN_SCHEDULE
        return key.startswith("methods.dagger.schedule.")  # its β values

    return not cond.get("levels") and any(other(*key_value(o)) for o in cond.get("overrides") or [])


FULL_COMMAND = ("python -m pipeline.study spec=conf/study/full.yaml engine=ray engine.address=HEAD:6379 "
                "tracking=server")


def designs_text(designs: dict) -> str:
    """One paragraph: this study's design and, where it is not that one, the full design of conf/study/full.yaml
    (study.json's `designs`, pipeline.studies.spec.designs)."""
    if not designs.get("this"):
        return ""
    text = f"**Designs.** This study: {_design(designs['this'])}."
    if designs.get("full"):
        text += (f" The full design: {_design(designs['full'])}; it is sized for a cluster "
                 f"(`{FULL_COMMAND}`, README: *the condition study past one machine*).")
    return text


def _design(d: dict) -> str:
    k = len(d["factors"])
    shape = f"the full 2^{k} = {d['factorial']} conditions" if d["design"] == "full" else \
        f"the half fraction 2^({k}−1) = {d['factorial']} conditions"
    extra = f", plus {d['extra']} extra condition{'s' * (d['extra'] != 1)}" if d["extra"] else ""
    return (f"`{d['spec']}`, {shape} of {k} two-level factors ({', '.join(d['factors'])}){extra}, for "
            f"{', '.join(d['methods'])} at training seeds {seed_range(d['seeds'])}")


def effect_cell(e: dict) -> str:
    """"effect [lo, hi]" of a main effect, bold when its interval excludes 0."""
    if e.get("effect") is None:
        return "–"
    ci = e.get("ci")
    text = _num(e["effect"]) + (f" [{_num(ci[0])}, {_num(ci[1])}]" if ci else "")
    return f"**{text}**" if ci and (ci[0] > 0 or ci[1] < 0) else text


def _num(x: float) -> str:
    return f"{x:+,.0f}" if abs(x) >= 100 else f"{x:+.2g}"


def _mean(values: list[float]) -> str:
    return f"{sum(values) / len(values):.2f}"


def _name(path: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(ROOT))
    except ValueError:
        return str(path)
