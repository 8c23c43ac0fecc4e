"""A real person as the expert in the rollout and seed stages (expert.kind keyboard or joystick).

The stage opens the session window (hgd.protocol.person) and waits for them, and writes the
rollouts completed so far after each one, so quitting or a crash keeps every completed rollout;
the doubt bar marks the threshold stage's tau when expert.session.threshold does not set one
(person_session).
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hgd.algorithms.methods import Need
from hgd.algorithms.records import Records
from hgd.algorithms.rollout import Novice
from hgd.errors import DataError
from hgd.person.config import SessionConfig
from hgd.protocol import ExpertSetup, MethodSetup
from pipeline.base import config as C
from pipeline.base.atomic import write_bytes
from pipeline.runner import StageContext, label_progress, relative
from pipeline.base.config import ROOT
from pipeline.base.layout import Layout
from pipeline.base.readers import read_tau


def person_collection(
    ctx: StageContext, setup: ExpertSetup, method: MethodSetup, novice: Novice | None, epoch: int, *,
    labels: int, max_steps: int, path: Path, inputs: Mapping[Need, Any] | None = None,
) -> tuple[Records, dict]:
    """A person's session (its gate reads `inputs`, as the method's needs name): after each completed
    rollout, every rollout completed so far is written to `path` (atomically). Returns the records and
    the session's metrics."""
    from hgd.protocol.person import collect_with_person

    completed: list[Records] = []
    counts = "{desc}: labels {n_fmt}/{total_fmt} · rollout "  # the console: labels and rollouts, no ETA

    print(f"{method.name} epoch {epoch}: opening the session window for you ({setup.kind}, {labels} labels to "
          "collect); Esc ends the session and keeps every completed rollout", file=sys.stderr)
    session = person_session(ctx)
    with ctx.progress(labels, f"{setup.kind} {method.name} epoch {epoch}", bar_format=counts + "1") as bar:
        def persist(records: Records) -> None:
            completed.append(records)
            write_bytes(path, Records.concatenate(completed).to_bytes(), now=True)  # kept if the session fails later
            bar.bar_format = counts + str(len(completed) + 1)

        outcome = collect_with_person(C.world(ctx.cfg), setup, method, novice, epoch, labels=labels, max_steps=max_steps,
                                      seed=ctx.cfg.seed, session=session, on_rollout_end=persist,
                                      progress=label_progress(bar), inputs=inputs)
    if outcome.rollouts == 0:
        raise DataError(f"the session ended ({outcome.reason}) before a rollout was complete: nothing written to "
                        f"{relative(path)}")
    if not outcome.complete:
        print(f"session ended early ({outcome.reason}): {outcome.rollouts} completed rollout(s), "
              f"{outcome.records.n_labels} labels kept in {relative(path)}", file=sys.stderr)
    return outcome.records, {"expert_kind": setup.kind, "session_end": outcome.reason,
                             "late_steps": outcome.late_steps}


def person_session(ctx: StageContext, pipeline_root: Path = ROOT / "outputs") -> SessionConfig:
    """expert.session; with its threshold null (and show_threshold true), tau from the threshold
    stage's file of this seed, if there is one: under the session's own root first, else the DVC
    pipeline's (`pipeline_root`). A file whose seed has no tau marks none."""
    session = C.session(ctx.cfg)
    if session.threshold is not None or not session.show_threshold:
        return session
    for layout in (ctx.layout, Layout(pipeline_root, ctx.layout.seed)):
        if layout.threshold().exists():
            tau = read_tau(layout.threshold())
            print(f"tau on the doubt bar: {'none (this seed has no tau)' if tau is None else f'{tau:.3g}'}, from "
                  f"{relative(layout.threshold())} (expert.session.threshold=X overrides it, "
                  "expert.session.show_threshold=false hides it)", file=sys.stderr)
            return dataclasses.replace(session, threshold=tau)
    return session
