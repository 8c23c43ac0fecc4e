"""Where the condition study and the main job meet, for the report's study section and first screen.

Two checks, because neither alone says "the same science":
- `same_sources`: the same hgd sources computed both (their `hgd_sha256`, pipeline.tracking.provenance).
  The hash covers the hgd library only, not the pipeline's stage code, the config or hgd's data files.
- `pair_main` / `reproduces_main`: the study's condition `main` (the main job's own configuration) gives
  the main job's per-seed final figures at the seeds both ran. The same code, config and seeds give the
  same bytes, so this checks what the hash leaves out, on those seeds.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

FIGURES = (("collision_rate", "collisions /m"), ("departure_rate", "departures /m"), ("progress", "progress"))


def sources(doc: Mapping | None) -> str | None:
    """The hgd_sha256 a results.json, study.json or study condition records (None where it records none)."""
    value = (doc or {}).get("hgd_sha256")
    return value if isinstance(value, str) and value else None


def same_sources(ran: Mapping, main: Mapping | None) -> bool | None:
    """Whether the study (``ran``: study.json or one of its conditions) and the main job (``main``: its
    results.json) were computed by the same hgd sources; None where either records no hash (a file made
    before they did)."""
    a, b = sources(ran), sources(main)
    return None if a is None or b is None else a == b


def named(study: Mapping, name: str) -> Mapping | None:
    """The study's condition called ``name``, or None."""
    return next((c for c in study.get("conditions") or [] if isinstance(c, Mapping) and c.get("name") == name), None)


@dataclasses.dataclass(frozen=True)
class Pairing:
    """The study's `main` beside the main job: the seeds both ran and, per method and figure, the two
    per-seed lists."""

    seeds: list[int]
    rows: list[tuple[str, str, list, list]]  # (method, figure's label, study per seed, main job per seed)

    @property
    def identical(self) -> bool:
        return all(a == b for _, _, a, b in self.rows)


def pair_main(study: Mapping, main: Mapping | None) -> Pairing | None:
    """The pairing, or None where the study has no condition `main` or there is no main job to pair with."""
    cond = named(study, "main")
    if cond is None or main is None:
        return None
    study_seeds = list(study.get("seeds") or [])
    index = {seed: k for k, seed in enumerate(main.get("seeds") or [])}
    seeds = [s for s in study_seeds if s in index]
    def at(values: list | None, k: int):
        return values[k] if isinstance(values, list) and k < len(values) else None

    rows = []
    ran = main.get("methods") or {}
    for m, entry in (cond.get("methods") or {}).items():
        if m not in ran:  # a method only one side ran: nothing to pair (the study section names it)
            continue
        ours = (ran[m] or {}).get("final") or {}
        for key, label in FIGURES:
            theirs = ((entry.get("final") or {}).get(key) or {}).get("per_seed")
            mine = (ours.get(key) or {}).get("per_seed")
            rows.append((m, label, [at(theirs, study_seeds.index(s)) for s in seeds], [at(mine, index[s]) for s in seeds]))
    return Pairing(seeds, rows)


def reproduces_main(study: Mapping, main: Mapping | None) -> bool | None:
    """Whether the study's `main` gives the main job's per-seed figures; None where nothing pairs them."""
    pairing = pair_main(study, main)
    return None if pairing is None or not pairing.seeds or not pairing.rows else pairing.identical


def overlap(study: Mapping, main: Mapping | None) -> list[str]:
    """Markdown: the study's condition `main` beside the main job's per-seed final figures at the seeds
    both ran, each method and figure identical or not (any difference is a defect, other stage code or
    another config or science than the main job's)."""
    pairing = pair_main(study, main)
    if pairing is None:
        return []
    if not pairing.seeds:
        return [f"The study's condition `main` is this main job's configuration, but they share no training seed "
                f"(study {', '.join(map(str, study.get('seeds', [])))}; main job "
                f"{', '.join(map(str, (main or {}).get('seeds') or []))}): nothing to set beside each other.", ""]
    rows = [f"| {m} | {label} | {', '.join(map(_cell, a))} | {', '.join(map(_cell, b))} | "
            f"{'identical' if a == b else '**differs**'} |" for m, label, a, b in pairing.rows]
    word = ("identical in every figure" if pairing.identical else "**not identical**: the study ran other code or "
            "another config than this main job")
    return [f"The study's condition `main` is this main job's configuration; at the seeds both ran "
            f"({', '.join(map(str, pairing.seeds))}) their final figures per seed are {word}.", "",
            "| method | figure | study (per seed) | main job (per seed) | |", "|---|---|---|---|---|", *rows, ""]


def _cell(x: float | None) -> str:
    return "–" if x is None else f"{x:.6g}"
