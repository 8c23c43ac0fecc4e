"""Stage `evaluate`: learning curve and driving performance of one method (python -m pipeline.evaluate method=M).

Learning curve (paper Figs. 3-4): every novice N_1 .. N_{K+1} of the method drives the
same eval.curve_starts test starts (hgd.evaluation.episodes.curve_episodes, each drive capped at
eval.drive_s) without intervention; rates per metre against the labels it was trained on.
Driving performance: the final novice from eval.final.starts test starts (start_episodes; the
curves' are their first), the table and the verdicts; and the paper's own drive (final_episodes:
eval.final.layouts layouts, totals over the first eval.final.samples samples), a paper-comparable
row whose drives (Records) are kept for the trajectory plots and the steering comparison (the
paper's Bhattacharyya is on that drive). The episodes start where eval.starts says (random: in
the set S, nominal: the lane centre) and are the same for every method, training seed and the
expert (compare).

Writes, in the seed's evaluation folder: curve.json (a list of points, one per novice:
labels and the keys of learning_curve_point), final.json (driving.summarise of the drives from
the test starts, with "per_start": driving.per_start of them, "steering_counts": the histogram of each
start's executed steering (driving.per_start_steering, for the Bhattacharyya distance on the test starts),
and "paper_drive": summarise of the paper's drive), drives.npz (the paper drive as Records), training.json (the method's
data-gathering rollouts of epochs 1..K: hgd.algorithms.burden.training_summary, for the report's
training table, with the takeovers by cause and the labels' error against the ideal expert; for a method
whose gate reads a critic, "critic_drives": the same summary of the critic's own novice-only drives; for one
that refits its thresholds, "threshold_refits": its refits per epoch (mean over epochs 1..K); and of
the fits of N_1..N_{K+1}, fits_stopped_early, the share that stopped before the epoch cap, and epochs_run,
their mean epochs).
"""

from __future__ import annotations

from hgd.algorithms.burden import training_summary
from hgd.algorithms.methods import Need
from hgd.algorithms.methods import method as get_method
from hgd.algorithms.records import Records
from hgd.algorithms.thrifty import threshold_refits
from hgd.evaluation.driving import (
    curve_episodes,
    driving_performance,
    final_episodes,
    learning_curve_point,
    per_start,
    per_start_steering,
    start_episodes,
)
from pipeline.base import config as C
from pipeline.base.atomic import write_bytes, write_json
from pipeline.runner import StageContext, run_stage
from pipeline.base.json_readers import BY_CAUSE, CRITIC_DRIVES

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

    starts, paper = start_episodes(world, ev), final_episodes(world, ev)
    with ctx.progress(len(starts) + len(paper), f"evaluate {method}: test drives", unit="drive") as bar:
        final, tests = driving_performance(novices[-1], world, starts, ev, progress=lambda k: bar.update(1))
        paper_drive, drives = driving_performance(novices[-1], world, paper, ev, progress=lambda k: bar.update(1))
    final = {**final, "per_start": per_start(tests, world, ev, starts), "paper_drive": paper_drive,
             "steering_counts": per_start_steering(tests, ev, len(starts))}
    rollouts = Records.concatenate([ctx.rollout(method, i) for i in range(1, epochs + 1)])
    out = layout.evaluation(method)
    training = {**training_summary(rollouts, world.dt, get_method(method).causes), **ctx.fits(owners)}
    if get_method(method).refits:  # the gate's threshold refits per epoch, the mean over epochs 1..K
        robot = C.method_setup(cfg, method).robot
        training["threshold_refits"] = sum(threshold_refits(ctx.rollout(method, i), robot)
                                           for i in range(1, epochs + 1)) / epochs
    if Need.CRITIC in get_method(method).needs:  # the critic's own novice-only drives, epochs 1..K (stage critic)
        critic = Records.concatenate([ctx.critic_episodes(method, i) for i in range(1, epochs + 1)])
        training[CRITIC_DRIVES] = {k: v for k, v in training_summary(critic, world.dt).items() if k != BY_CAUSE}
    write_json(out / "training.json", training)
    write_json(out / "curve.json", curve)
    write_json(out / "final.json", final)
    write_bytes(out / "drives.npz", drives.to_bytes())
    return {"final": {k: v for k, v in final.items() if k not in ("per_start", "steering_counts")}, "learning_curve_last": curve[-1], "labels_final": labels[-1]}


if __name__ == "__main__":
    run_stage("evaluate", run, takes=("method",))
