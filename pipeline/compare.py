"""Stage `compare`: Bhattacharyya distance of each method's steering to the expert's, on matched
drives (python -m pipeline.compare).

Two references drive the same episodes as the final novices: the simulated person of the config
(expert.human; for a person-collected run, the simulated person its config holds) and the person of
the `ideal` preset (conf/expert/ideal.yaml: no delay, noise or overcorrection), both with the
config's pi_H (expert.driver). Each distribution is a histogram of executed steering angles with
eval.steering.bins equal bins on [-eval.steering.range, eval.steering.range] (saturated angles
clipped into the edge bins); D_B = -ln sum sqrt(p q).

The headline distance is on the eval.final.starts test starts, the drives every other final figure
rests on (hgd.evaluation.episodes.start_episodes): each novice's per-start histograms (stage evaluate's
final.json steering_counts) pooled against the reference's on the same starts; the per-start
histograms of the references go to steering.json, so the report's two-level bootstrap can resample
the starts. The paper's own drive (final_episodes: eval.final.layouts layouts, its first
eval.final.samples samples; the paper's Bhattacharyya metric is on its 5,000-sample drive) keeps its
own distances, paper_bhattacharyya*.

compare.json: {m: {"bhattacharyya", "bhattacharyya_ideal": D_B vs the config's expert and the ideal one on
the test starts, "paper_bhattacharyya", "paper_bhattacharyya_ideal": on the paper drive} for each evaluated
method m, "expert" and "ideal": driving.summarise of each reference's paper drives,
"hgdagger_closer_than_dagger_pct" when both are present (test starts)}; steering.json: {"expert", "ideal":
[per start: counts]}; the config expert's paper drives (Records) go to layout.expert_drives.
"""

from __future__ import annotations

import dataclasses
from functools import partial

import numpy as np

from hgd.algorithms.methods import DAGGER, HGDAGGER
from hgd.evaluation.bhattacharyya import distance_from_counts
from hgd.evaluation.driving import (
    driving_performance,
    drive_episodes,
    final_episodes,
    per_start_steering,
    start_episodes,
    steering_samples,
)
from hgd.evaluation.metrics import bhattacharyya_distance
from hgd.protocol import make_expert
from pipeline.base import config as C
from pipeline.base.atomic import write_bytes, write_json
from pipeline.runner import StageContext, run_stage
from pipeline.base.readers import MissingArtifact
from pipeline.base.json_readers import REFERENCES, read_final
from pipeline.reporting.results import compared_methods
from pipeline.stages import made_by



def run(ctx: StageContext) -> dict:
    cfg, layout = ctx.cfg, ctx.layout
    world, ev = C.world(cfg), C.evaluation(cfg)
    present = [m for m in compared_methods(cfg) if (layout.evaluation(m) / "drives.npz").exists()]
    if not present:
        raise MissingArtifact(f"no test drives for seed {layout.seed} under {layout.root / 'eval'}: run the evaluate stage first")
    setup = dataclasses.replace(C.expert_setup(cfg), kind="simulated", input=None)
    ideal = dataclasses.replace(setup, human=C.preset_human("ideal"))
    experts = {"expert": make_expert(world, setup)}
    if ideal.human != setup.human:
        experts["ideal"] = make_expert(world, ideal)
    paper, starts = final_episodes(world, ev), start_episodes(world, ev)
    summaries, paper_drives, counts = {}, {}, {}
    with ctx.progress(len(experts) * (len(paper) + len(starts)), "compare: expert drives", unit="drive") as bar:
        for name, expert in experts.items():
            summaries[name], paper_drives[name] = driving_performance(expert, world, paper, ev,
                                                                      progress=lambda k: bar.update(1))
            drives = drive_episodes(expert, world, starts, progress=lambda k: bar.update(1))
            counts[name] = per_start_steering(drives, ev, len(starts))
    if "ideal" not in experts:  # the config's own person is the ideal one: the same drives
        summaries["ideal"], paper_drives["ideal"], counts["ideal"] = summaries["expert"], paper_drives["expert"], counts["expert"]
    span = (-ev.steering.range, ev.steering.range)
    methods = {}
    for method in present:
        final = read_final(layout.evaluation(method) / "final.json", partial(made_by, "evaluation", method))
        if "steering_counts" not in final:
            raise MissingArtifact(f"{layout.evaluation(method) / 'final.json'} has no steering_counts: rerun the "
                                  f"{made_by('evaluation', method)} stage")
        pooled = np.sum(final["steering_counts"], axis=0)
        steering = steering_samples(ctx.test_drives(method))
        methods[method] = {
            **{key: float(distance_from_counts(pooled, np.sum(counts[ref], axis=0))) for key, ref in REFERENCES.items()},
            **{f"paper_{key}": bhattacharyya_distance(steering, steering_samples(paper_drives[ref]), bins=ev.steering.bins,
                                                      range=span, clip=True) for key, ref in REFERENCES.items()},
        }
    result: dict = {**methods, "expert": summaries["expert"], "ideal": summaries["ideal"]}
    if DAGGER in methods and HGDAGGER in methods and methods[DAGGER]["bhattacharyya"] > 0:
        # the paper: HG-DAgger's steering was 21.1 % closer to the human's than DAgger's
        result[f"{HGDAGGER}_closer_than_{DAGGER}_pct"] = 100.0 * (
            1.0 - methods[HGDAGGER]["bhattacharyya"] / methods[DAGGER]["bhattacharyya"])
    write_bytes(layout.expert_drives, paper_drives["expert"].to_bytes())
    write_json(layout.reference_steering, counts)
    write_json(layout.compare, result)
    return result


if __name__ == "__main__":
    run_stage("compare", run)
