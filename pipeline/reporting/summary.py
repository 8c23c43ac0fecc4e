"""The report's first screen: what the paper reported, what we measured and the verdict, per claim,
one sentence on which method does best on what, and the learning curves.

Everything here is read from results.json's own figures (pipeline.reporting.results); nothing is decided
here that the claims (hgd.evaluation.claims) did not decide.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from hgd.algorithms.methods import BC, DAGGER, HGDAGGER, display_name
from hgd.evaluation.stats import verdict_word
from pipeline.reporting.markdown import fmt, interval, seed_range, table
from pipeline.reporting.overlap import same_sources


def _get(data: Any, *keys: str) -> Any:
    for key in keys:
        data = data.get(key) if isinstance(data, Mapping) else None
    return data


def _diff(numbers: Mapping, quantity: str, pair: str) -> str:
    return interval(_get(numbers, quantity, pair, "diff"))


def paper_line(claim: str, paper: Mapping) -> str:
    """What the paper reported for `claim`, from its own numbers (hgd/evaluation/paper_results.json)."""
    d, s = paper.get("driving", {}), paper.get("safety", {})
    if claim == "R1":
        return "HG-DAgger's learning curves at or below DAgger's and BC's (Figs. 3–4)"
    if claim == "R2":
        return (f"from P̂′ {fmt(_get(s, 'outside', 'collision_rate'))} vs {fmt(_get(s, 'inside', 'collision_rate'))} "
                f"collisions /m and {fmt(_get(s, 'outside', 'departure_rate'))} vs {fmt(_get(s, 'inside', 'departure_rate'))} "
                "departures /m (Table I)")
    if claim == "R3":
        return f"τ ≈ {fmt(paper.get('tau'))} near-optimal for classifying free vs occupied space (Fig. 8)"
    if claim == "R4":
        return "Bhattacharyya " + " < ".join(f"{display_name(m)} {fmt(_get(d, m, 'bhattacharyya'))}"
                                             for m in (HGDAGGER, DAGGER, BC))
    return (f"HG-DAgger {_get(d, HGDAGGER, 'collisions')} collisions, {_get(d, HGDAGGER, 'departures')} "
            "departures in its 5,000 test samples (Table II)")


def measured_line(claim: str, numbers: Mapping, entry: Mapping | None = None) -> str:
    """The figures a claim's verdict rests on, mean [95 % interval over seeds] (``entry``: the claim, for R3's
    signed log2 and direction)."""
    if claim == "R1":
        hg_dg, hg_bc = f"{HGDAGGER}-{DAGGER}", f"{HGDAGGER}-{BC}"  # the claims' paired differences
        return (f"collisions /m HG-DAgger − DAgger {_diff(numbers, 'collision_rate', hg_dg)}, "
                f"− BC {_diff(numbers, 'collision_rate', hg_bc)}; departures /m − DAgger "
                f"{_diff(numbers, 'departure_rate', hg_dg)}, − BC {_diff(numbers, 'departure_rate', hg_bc)}")
    if claim == "R2":
        return (f"P̂′ − P̂: collisions /m {_diff(numbers, 'collision_rate', 'outside-inside')}, departures /m "
                f"{_diff(numbers, 'departure_rate', 'outside-inside')}")
    if claim == "R3":
        signed = (entry or {}).get("signed_log2")
        where = {"below": ", τ below the optimum", "above": ", τ above the optimum"}.get((entry or {}).get("direction"), "")
        return (f"τ {interval(numbers.get('tau'))}, optimum {interval(numbers.get('optimum'))}, "
                + (f"log2(τ/optimum) {interval(signed)}{where}, " if signed else "")
                + f"abs log2(τ/optimum) {interval(numbers.get('abs_log2_ratio'))}")
    if claim == "R4":
        return ", ".join(f"{display_name(m)} {interval(numbers.get(m))}" for m in (HGDAGGER, DAGGER, BC))
    return "collisions + departures per seed: " + ", ".join(
        f"{display_name(m)} {interval(_get(numbers, m, 'events'))}" for m in (HGDAGGER, DAGGER, BC)
        if _get(numbers, m, "events") is not None) if numbers else ""


def best_sentence(results: Mapping) -> str:
    """Which method has the lowest mean collision rate, departure rate and Bhattacharyya distance on the
    final test drives (means over seeds; whether a difference is decided is the claims' verdicts)."""
    methods = results.get("methods", {})
    parts = []
    for key, what in (("collision_rate", "collisions /m"), ("departure_rate", "departures /m"),
                      ("bhattacharyya", "Bhattacharyya distance to the human")):
        means = {m: _get(d, "final", key, "mean") for m, d in methods.items()}
        means = {m: v for m, v in means.items() if isinstance(v, (int, float))}
        if len(means) < 2:
            continue
        ranked = sorted(means, key=lambda m: means[m])
        ties = [m for m in ranked if means[m] == means[ranked[0]]]
        lead = " and ".join(display_name(m) for m in ties)
        runner = next((m for m in ranked if m not in ties), None)
        tail = f" (next {display_name(runner)}, {fmt(means[runner])})" if runner else ""
        parts.append(f"{what}: {lead} ({fmt(means[ranked[0]])}){tail}")
    if not parts:
        return ""
    starts = {_get(d, "final", key, "starts") for d in methods.values()
              for key in ("collision_rate", "departure_rate", "bhattacharyya")} - {None}
    on = f"{starts.pop()} test starts per seed" if len(starts) == 1 else "the test drives"
    return (f"**Lowest mean on the final novices' drives ({on}, mean over {len(results.get('seeds', []))} seeds)** — "
            + "; ".join(parts) + ". Whether a difference is decided is the verdict's, in the table above.")


ASSUMPTION = (
    "**The assumption beside these verdicts.** One simulated person labels under every method, and the `human` "
    "preset's over-correction applies only where that person labels without driving — under DAgger's shared "
    "control. That is the paper's hypothesis, modelled, not measured: it favours HG-DAgger over DAgger in R1, R4 "
    "and final by assumption.")


def ideal_column(ideal: Mapping | None, main: Mapping | None = None) -> tuple[str | None, str]:
    """(the column's header or None, the sentence) for the verdicts under the `ideal` expert: the study's
    `main-ideal` condition (pipeline.reporting.study.condition). It differs from the main job (``main``: its
    results.json) only in the expert where the same hgd sources computed both, the study's `main` reproduces
    the main job's per-seed figures at the same commit as `main-ideal` (in a file without the hash: where the
    commits match) and both ran the same seeds; otherwise the sentence says what else differs. At other
    seeds each cell also gives the study's `main` verdict (the human expert at the study's seeds):
    `ideal_cell`."""
    if not ideal or not isinstance(ideal.get("claims"), Mapping):
        return None, ("The same verdicts under the `ideal` expert (no over-correction) would come from the condition "
                      "study's `main-ideal` condition; the committed study does not carry it yet, so they are not "
                      "shown here.")
    commit, main_commit = str(ideal.get("git_commit") or "unknown")[:7], str((main or {}).get("git_commit") or "unknown")[:7]
    same, reproduced = same_sources(ideal, main), ideal.get("reproduces_main")
    human = ideal.get("human") or {}  # the study's `main`: what vouches for the stage code, at its own commit
    if reproduced and str(human.get("git_commit") or commit)[:7] != commit:
        reproduced = None  # `main` ran other stage code than `main-ideal`: it vouches for its own commit only
    if same is None:  # a file without the hash: the commits decide
        twin = commit == main_commit != "unknown" and reproduced is not False
        where = "" if commit == main_commit else f", while the main job ran at {main_commit}"
    elif same:
        twin = reproduced is True
        where = ", computed by the main job's hgd sources" + (
            ", and the study's `main` condition gives the main job's per-seed figures" if twin else
            ", but the study's `main` condition does not give the main job's per-seed figures" if reproduced is False
            else ", though no condition `main` of the study at its commit checks the stage code and config")
    else:
        twin, where = False, f", computed by other hgd sources than the main job's (at {main_commit})"
    tail = ", so it differs from the main job only in the expert" if twin else ": it may differ in more than the expert"
    sentence = (f"The last column gives each verdict under the `ideal` expert (no over-correction): the condition "
                f"study's `main-ideal` condition, at commit {commit}{where}")
    if _other_seeds(ideal, main):
        seeds, theirs = seed_range(ideal["seeds"]), seed_range((main or {})["seeds"])
        more = (" and in its seeds" if twin else "")
        sentence += (f"{', so it differs from the main job in the expert' if twin else tail}{more}: it ran seeds "
                     f"{seeds}, the main job {theirs}, and a verdict can change with the seeds alone. In brackets, "
                     f"the study's `main` (the human expert, seeds {seeds}): where it and `ideal` agree and the main "
                     "job differs, the seeds made the difference, not the expert.")
        header = f"verdict, `ideal` expert, seeds {seeds} (the human at those seeds)"
    else:
        sentence += f"{tail}."
        header = "verdict, `ideal` expert"
    return header, sentence


def ideal_cell(ideal: Mapping, main: Mapping | None, claim: str) -> str:
    """The `ideal` column's cell: the `ideal` verdict and, where the study ran other seeds than the main job,
    the study's `main` verdict at those seeds in brackets."""
    word = verdict_word((ideal.get("claims") or {}).get(claim, {}))
    human = (ideal.get("human") or {}).get("claims") or {}
    return f"{word} ({verdict_word(human[claim])})" if _other_seeds(ideal, main) and claim in human else word


def _other_seeds(ideal: Mapping, main: Mapping | None) -> bool:
    seeds, theirs = ideal.get("seeds"), (main or {}).get("seeds")
    return bool(seeds) and bool(theirs) and list(seeds) != list(theirs)


def first_screen(results: Mapping, paper: Mapping, curves_figure: str | None, ideal: Mapping | None = None) -> list[str]:
    """The table of claims, the best-method sentence and the learning-curve figure (a run without the
    paper's three methods has no verdicts, and says why instead of the table); ``ideal``: the study's
    `main-ideal` condition, whose verdicts stand beside the main job's."""
    claims = results.get("claims", {})
    if claims and all("statement" in c for c in claims.values()):
        header, sentence = ideal_column(ideal, results)
        rows = [[f"**{k}**", paper_line(k, paper), measured_line(k, c.get("numbers") or {}, c), f"**{verdict_word(c)}**",
                 *([ideal_cell(ideal, results, k)] if header and ideal else [])]
                for k, c in claims.items()]
        lines = [table(["claim", "what the paper reported", "what we measured (mean [95 % interval over seeds])",
                        "verdict", *([header] if header else [])], rows), "", f"{ASSUMPTION} {sentence}", ""]
    else:
        lines = ["**No verdicts:** " + " ".join(sorted({str(c.get("sentence", "")) for c in claims.values()})), ""]
    lines += [best_sentence(results), ""]
    if curves_figure:
        lines += [f"![Learning curves: mean over seeds, bars the 95 % interval]({curves_figure})", ""]
    return lines
