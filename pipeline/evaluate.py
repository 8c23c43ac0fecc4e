"""Stage `evaluate`: learning curve and driving performance of one method (python -m pipeline.evaluate method=M).

Learning curve (paper Figs. 3-4): every novice N_1 .. N_{K+1} of the method drives the
same fixed episodes (hgd.evaluation.driving.curve_episodes) without intervention; rates
per metre against the labels it was trained on. Driving performance (Table II): the final
novice on other fixed episodes (final_episodes), totals over the first eval.final_samples
samples; its drives (Records) are kept for the trajectory plots and the steering
comparison. The episodes start where eval.starts says (random: in the set S, nominal: the
lane centre) and are the same for every method, training seed and the expert (compare).

Writes, in the seed's evaluation folder: curve.json (a list of points, one per novice:
labels and the keys of learning_curve_point), final.json (driving.summarise of the test
drives), drives.npz (the test drives as Records), training.json (the method's data-gathering
rollouts of epochs 1..K: hgd.algorithms.burden.training_summary, for the report's training
table).
"""

from __future__ import annotations

from hgd.algorithms.burden import training_summary
from hgd.algorithms.records import Records
from hgd.evaluation.driving import (
    curve_episodes,
    driving_performance,
    final_episodes,
    learning_curve_point,
)
from pipeline import config as C
from pipeline.atomic import write_bytes, write_json
from pipeline.common import StageContext, run_stage

SERIES = ("collision_rate", "departure_rate", "stall_rate", "progress")  # logged per point, step = labels


def run(ctx: StageContext, method: str) -> dict:
    cfg, layout = ctx.cfg, ctx.layout
    world, ev, epochs = C.world(cfg), C.evaluation(cfg), C.protocol(cfg).epochs
    owners = [(None, 0)] + [(method, i) for i in range(1, epochs + 1)]
    novices = [ctx.novice(m, i) for m, i in owners]
    labels = [ctx.dataset(m, i).n_labels for m, i in owners]

    episodes = curve_episodes(world, ev)
    curve = []
    with ctx.progress(len(novices) * len(episodes), f"evaluate {method}: learning curve", unit="drive") as bar:
        for novice, n_labels in zip(novices, labels):
            point = {"labels": n_labels,
                     **learning_curve_point(novice, world, episodes, ev, progress=lambda k: bar.update(1))}
            curve.append(point)
            for key in SERIES:
                ctx.log_series(f"curve.{method}.{key}", point[key], step=n_labels)

    episodes = final_episodes(world, ev)
    with ctx.progress(len(episodes), f"evaluate {method}: test drives", unit="drive") as bar:
        final, drives = driving_performance(novices[-1], world, episodes, ev, progress=lambda k: bar.update(k - bar.n))
    rollouts = Records.concatenate([ctx.rollout(method, i) for i in range(1, epochs + 1)])
    out = layout.evaluation(method)
    write_json(out / "training.json", training_summary(rollouts, world.dt))
    write_json(out / "curve.json", curve)
    write_json(out / "final.json", final)
    write_bytes(out / "drives.npz", drives.to_bytes())
    return {"final": final, "learning_curve_last": curve[-1], "labels_final": labels[-1]}


if __name__ == "__main__":
    run_stage("evaluate", run, takes=("method",))
