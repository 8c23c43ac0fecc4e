"""Stage `compare`: Bhattacharyya distance of each method's steering to the expert's, on matched
drives (python -m pipeline.compare).

Each method's final novice drove the paper drive's test episodes (stage evaluate's drives.npz:
hgd.evaluation.episodes.final_episodes, the same layouts, starts and step caps for every
method and training seed; the paper's Bhattacharyya metric is on its 5,000-sample drive, so
ours is on that drive, not on the eval.final_starts test starts, whose steering is not kept). Two references drive the same episodes: the simulated person of
the config (expert.human; for a person-collected run, the simulated person its config holds) and
the person of the `ideal` preset (conf/expert/ideal.yaml: no delay, noise or overcorrection), both
with the config's pi_H (expert.driver). Each
distribution is a histogram of executed steering angles with eval.steering_bins equal bins
on [-eval.steering_range, eval.steering_range] (saturated angles clipped into the edge
bins); D_B = -ln sum sqrt(p q).

compare.json: {m: {"bhattacharyya": D_B vs the config's expert, "bhattacharyya_ideal": D_B vs
the ideal expert} for each evaluated method m, "expert" and "ideal": driving.summarise of each
reference's drives, "hgdagger_closer_than_dagger_pct" when both are present}; the config
expert's drives (Records) go to layout.expert_drives.
"""

from __future__ import annotations

import dataclasses

from hgd.evaluation.driving import driving_performance, final_episodes, steering_samples
from hgd.evaluation.metrics import bhattacharyya_distance
from hgd.protocol import make_expert
from pipeline.base import config as C
from pipeline.base.atomic import write_bytes, write_json
from pipeline.base.common import StageContext, run_stage
from pipeline.base.readers import MissingArtifact
from pipeline.results import compared_methods


def run(ctx: StageContext) -> dict:
    cfg, layout = ctx.cfg, ctx.layout
    world, ev = C.world(cfg), C.evaluation(cfg)
    present = [m for m in compared_methods(cfg) if (layout.evaluation(m) / "drives.npz").exists()]
    if not present:
        raise MissingArtifact(f"no test drives for seed {layout.seed} under {layout.root / 'eval'}: run the evaluate stage first")
    setup = dataclasses.replace(C.expert_setup(cfg), kind="simulated", input=None)
    ideal = dataclasses.replace(setup, human=C.preset_human("ideal"))
    episodes = final_episodes(world, ev)
    with ctx.progress(2 * len(episodes), "compare: expert drives", unit="drive") as bar:
        expert, expert_drives = driving_performance(make_expert(world, setup), world, episodes, ev,
                                                    progress=lambda k: bar.update(1))
        if ideal.human == setup.human:
            ideal_summary, ideal_drives = expert, expert_drives
        else:
            ideal_summary, ideal_drives = driving_performance(make_expert(world, ideal), world, episodes, ev,
                                                              progress=lambda k: bar.update(1))
    span = (-ev.steering_range, ev.steering_range)
    references = {"bhattacharyya": steering_samples(expert_drives), "bhattacharyya_ideal": steering_samples(ideal_drives)}
    methods = {}
    for method in present:
        steering = steering_samples(ctx.test_drives(method))
        methods[method] = {key: bhattacharyya_distance(steering, reference, bins=ev.steering_bins, range=span, clip=True)
                           for key, reference in references.items()}
    result: dict = {**methods, "expert": expert, "ideal": ideal_summary}
    if "dagger" in methods and "hgdagger" in methods and methods["dagger"]["bhattacharyya"] > 0:
        # the paper: HG-DAgger's steering was 21.1 % closer to the human's than DAgger's
        result["hgdagger_closer_than_dagger_pct"] = 100.0 * (
            1.0 - methods["hgdagger"]["bhattacharyya"] / methods["dagger"]["bhattacharyya"])
    write_bytes(layout.expert_drives, expert_drives.to_bytes())
    write_json(layout.compare, result)
    return result


if __name__ == "__main__":
    run_stage("compare", run)
