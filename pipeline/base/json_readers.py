"""The JSON artifacts the report, track and headline stages read, each checked for the shape,
types and finiteness its readers rely on: a truncated, list-shaped, hand-edited or NaN-only file
is a DataError naming it and the stage that makes it (exit 2 from a command), never a
TypeError, KeyError or a seed silently left out.

A figure is a finite number or null (pipeline.base.atomic writes NaN and infinity as null; a NaN
or Infinity token in a file is refused where a figure is read)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pipeline.base.readers import MadeBy, _json_is, read_json

COUNTS = ("collisions", "departures", "stalls", "samples", "labels", "rows", "takeovers", "interventions", "n")


def _figure(v: Any) -> bool:
    return v is None or _json_is(v, float)


def _figures(data: Any, where: str = "", words: tuple[str, ...] = ()) -> str | None:
    """What is wrong with a mapping of figures, `words` its keys that name things (None: nothing)."""
    if not isinstance(data, dict):
        return f"{where or 'it'} must be an object of figures, got {type(data).__name__}"
    bad = [k for k, v in data.items() if not (_figure(v) or (k in words and isinstance(v, str)))]
    return f"{where}{'.' if where else ''}{bad[0]} must be a finite number or null, got {data[bad[0]]!r}" if bad else None


def _figures_list(data: Any, where: str, needs: str | None = None, words: tuple[str, ...] = ()) -> str | None:
    if not isinstance(data, list) or not data:
        return f"{where} must be a non-empty list of points"
    for i, point in enumerate(data):
        problem = _figures(point, f"{where}[{i}]", words)
        if problem is None and needs is not None and not _json_is(point.get(needs), float):
            problem = f"{where}[{i}] lacks a finite {needs}"
        if problem:
            return problem
    return None


def _per_start(data: Any) -> str | None:
    """final.json's per_start: equal-length lists of finite numbers (or true/false), one entry per start."""
    if not isinstance(data, dict) or not data:
        return "per_start must be an object of per-start lists"
    lengths = {len(v) if isinstance(v, list) else -1 for v in data.values()}
    if len(lengths) != 1 or -1 in lengths:
        return "per_start must hold lists of one length (one entry per test start)"
    for key, values in data.items():
        if not all(isinstance(v, bool) or _json_is(v, float) for v in values):
            return f"per_start.{key} must hold finite numbers"
    return None


def _histograms(data: Any, where: str) -> str | None:
    """Per-start histograms: a non-empty list of equal-length lists of non-negative whole numbers."""
    if not isinstance(data, list) or not data or not all(isinstance(h, list) and h for h in data):
        return f"{where} must be a non-empty list of per-start histograms (lists of counts)"
    if len({len(h) for h in data}) != 1:
        return f"{where} must hold histograms of one length (the steering bins)"
    if not all(isinstance(c, int) and not isinstance(c, bool) and c >= 0 for h in data for c in h):
        return f"{where} must hold non-negative whole counts"
    return None


def read_steering(path: Path, made_by: MadeBy) -> dict:
    """The references' per-start steering histograms (steering.json: {reference: [per start: counts]})."""
    def check(data: dict) -> str | None:
        return next((p for k, v in data.items() if (p := _histograms(v, k))), None)
    return read_json(path, made_by, check=check)


def read_final(path: Path, made_by: MadeBy) -> dict:
    """A method's final test-drive figures (final.json: the test starts' summary, its per_start lists
    and the paper drive's summary): every figure null is refused, not dropped."""
    def check(data: dict) -> str | None:
        if not isinstance(data, dict):
            return _figures(data)
        figures = {k: v for k, v in data.items() if k not in ("paper_drive", "per_start", "steering_counts")}
        return (_figures(figures) or ("paper_drive" in data and _figures(data["paper_drive"], "paper_drive"))
                or ("per_start" in data and _per_start(data["per_start"]))
                or ("steering_counts" in data and _histograms(data["steering_counts"], "steering_counts"))
                or (None if any(v is not None for k, v in figures.items() if k not in COUNTS) else
                    "holds no finite figure (every rate is NaN): this seed's evaluation is empty"))
    return read_json(path, made_by, check=check)


BY_CAUSE = "takeovers_by_cause"  # training.json's and results.json's mapping {cause: figure or summary}
#: compare.json's distance keys, on the test starts (with paper_<key> on the paper drive), each against its
#: reference in steering.json: the config's simulated person ("expert") and the ideal one
REFERENCES = {"bhattacharyya": "expert", "bhattacharyya_ideal": "ideal"}
CRITIC_DRIVES = "critic_drives"  # training.json's figures of a critic's own novice-only drives (ThriftyDAgger)


def read_training(path: Path, made_by: MadeBy) -> dict:
    """A method's training rollouts' figures (training.json), with takeovers_by_cause {cause: count}."""
    def check(data: dict) -> str | None:
        if not isinstance(data, dict):
            return _figures(data)
        return (_figures({k: v for k, v in data.items() if k not in (BY_CAUSE, CRITIC_DRIVES)})
                or (BY_CAUSE in data and _figures(data[BY_CAUSE], BY_CAUSE))
                or (CRITIC_DRIVES in data and _figures(data[CRITIC_DRIVES], CRITIC_DRIVES)) or None)
    return read_json(path, made_by, check=check)


def read_curve(path: Path, made_by: MadeBy) -> list:
    """A learning curve (curve.json): a list of points, each with its labels."""
    return read_json(path, made_by, check=lambda data: _figures_list(data, "the curve", needs="labels"))


def read_compare(path: Path, made_by: MadeBy) -> dict:
    """compare.json: per method a distance (or {bhattacharyya, bhattacharyya_ideal}); expert and ideal summaries."""
    def check(data: dict) -> str | None:
        for key, value in data.items():
            problem = _figures(value, key) if isinstance(value, dict) or key in ("expert", "ideal") else (
                None if _figure(value) else f"{key} must be a finite number, null or an object, got {value!r}")
            if problem:
                return problem
        return None
    return read_json(path, made_by, types={"expert": dict}, check=check)


def read_fallback(path: Path, made_by: MadeBy) -> dict:
    """A fallback evaluation (fallback.json): tau null with a note, or its curves and figures at the multiple."""
    def check(data: dict) -> str | None:
        if data["tau"] is None:
            return None
        for key in ("tau_multiple", "hold_s"):
            if not _json_is(data.get(key), float):
                return f"{key} must be a finite number, got {data.get(key)!r}"
        curves, at = data.get("curves"), data.get("at_multiple")
        if not isinstance(curves, dict) or not curves or not isinstance(at, dict):
            return "curves and at_multiple must be objects"
        for name, curve in curves.items():
            problem = (_figures_list(curve, f"curves.{name}", needs="multiple", words=("fallback",))
                       or _figures(at.get(name), f"at_multiple.{name}", ("fallback",)))
            if problem is None and len(curve) != len(next(iter(curves.values()))):
                problem = f"curves.{name} has {len(curve)} points, not those of the other curves"
            if problem:
                return problem
        return None
    return read_json(path, made_by, types={"tau": (float, type(None))}, check=check)


def read_stage_metrics(path: Path, made_by: MadeBy) -> dict:
    """A stage's metrics file (outputs/metrics/<stage>.json): {"seed_<s>": {figure...}, ...}."""
    def check(data: dict) -> str | None:
        for key, value in data.items():
            if key.startswith("seed_") and not isinstance(value, dict):
                return f"{key} must be an object, got {type(value).__name__}"
            odd = [k for k, v in (value.items() if key.startswith("seed_") else ()) if isinstance(v, float) and not _figure(v)]
            if odd:
                return f"{key}.{odd[0]} must be a finite number or null, got {value[odd[0]]!r}"
        return None
    return read_json(path, made_by, check=lambda d: check(d) if isinstance(d, dict) else "holds no object")


def read_results(path: Path) -> dict:
    """results.json as track and headline read it: seeds, per method its final, training, curves and
    fallback summaries; claims."""
    def summary(value: Any, where: str) -> str | None:
        if not isinstance(value, dict):
            return f"{where} must be an object"
        for k, v in value.items():
            if not isinstance(v, dict) or not _figure(v.get("mean")) or not isinstance(v.get("per_seed", []), list):
                return f"{where}.{k} must be a summary (mean, per_seed)"
            if v.get("ci") is not None and not (isinstance(v["ci"], list) and len(v["ci"]) == 2 and all(map(_figure, v["ci"]))):
                return f"{where}.{k}.ci must be [lo, hi] or null"
            if not all(map(_figure, v.get("per_seed", []))):
                return f"{where}.{k}.per_seed must hold finite numbers or nulls"
        return None

    def check(data: dict) -> str | None:
        if not all(_json_is(s, int) for s in data["seeds"]) or not data["seeds"]:
            return "seeds must list whole numbers"
        for m, d in data["methods"].items():
            if not isinstance(d, dict):
                return f"methods.{m} must be an object"
            training = d.get("training", {})
            problem = (summary(d.get("final", {}), f"methods.{m}.final")
                       or summary({k: v for k, v in training.items() if k != BY_CAUSE} if isinstance(training, dict)
                                  else training, f"methods.{m}.training")
                       or (isinstance(training, dict) and BY_CAUSE in training
                           and summary(training[BY_CAUSE], f"methods.{m}.training.{BY_CAUSE}")) or None)
            fallback = d.get("fallback") or {}
            if problem is None and not isinstance(fallback, dict):
                problem = f"methods.{m}.fallback must be an object"
            for name in ("brake", "expert"):
                if problem is None and name in fallback:
                    fb = fallback[name]
                    problem = (summary(fb.get("at_multiple"), f"methods.{m}.fallback.{name}.at_multiple")
                               if isinstance(fb, dict) else f"methods.{m}.fallback.{name} must be an object")
            curves = d.get("learning_curves", [])
            if problem is None and not isinstance(curves, list):
                problem = f"methods.{m}.learning_curves must be a list of curves"
            for i, curve in enumerate(curves if problem is None else []):
                problem = problem or _figures_list(curve, f"methods.{m}.learning_curves[{i}]", needs="labels")
            if problem:
                return problem
        claims = data.get("claims", {})
        if not isinstance(claims, dict) or not all(isinstance(c, dict) for c in claims.values()):
            return "claims must be an object of verdicts"
        return None
    return read_json(path, "report", types={"seeds": list, "methods": dict}, check=check)
