"""Stage `compare`: Bhattacharyya distance of each method's steering to the expert's (python -m pipeline.compare).

The expert (the simulated person of the config) drives the same fixed test layouts for
the same number of samples as the novices' test drives; each distribution is a
histogram of executed steering angles with eval.steering_bins equal bins on
[-eval.steering_range, eval.steering_range] (saturated angles clipped into the edge bins);
D_B = -ln sum sqrt(p q).
"""

from __future__ import annotations

from hgd.algorithms.gates import METHODS
from hgd.evaluation.driving import driving_performance, fixed_layouts, steering_samples
from hgd.evaluation.metrics import bhattacharyya_distance
from hgd.protocol import make_expert
from pipeline import config as C
from pipeline.artifacts import MissingArtifact, drives_to_bytes, read_drives, write_bytes, write_json
from pipeline.common import StageContext, run_stage


def run(ctx: StageContext) -> dict:
    cfg, layout = ctx.cfg, ctx.layout
    world, ev = C.world(cfg), C.evaluation(cfg)
    present = [m for m in METHODS if (layout.evaluation(m) / "drives.npz").exists()]
    if not present:
        raise MissingArtifact(f"no test drives under {layout.root / 'eval'}: run the evaluate stage first")
    expert = make_expert(world, C.expert_setup(cfg))
    final_layouts = fixed_layouts(world, ev.final_layouts, ev.layout_seed + 1)
    expert_final, expert_drives = driving_performance(expert, world, final_layouts, ev.final_samples)
    reference = steering_samples(expert_drives)
    span = (-ev.steering_range, ev.steering_range)
    distances = {}
    for method in present:
        steering = steering_samples(read_drives(layout.evaluation(method) / "drives.npz", world, f"evaluate (method={method})"))
        distances[method] = bhattacharyya_distance(steering, reference, bins=ev.steering_bins, range=span, clip=True)
    result: dict = {**distances, "expert": expert_final}
    if "dagger" in distances and "hgdagger" in distances and distances["dagger"] > 0:
        # the paper: HG-DAgger's steering was 21.1 % closer to the human's than DAgger's
        result["hgdagger_closer_than_dagger_pct"] = 100.0 * (1.0 - distances["hgdagger"] / distances["dagger"])
    write_bytes(layout.root / "eval" / "expert_drives.npz", drives_to_bytes(expert_drives))
    write_json(layout.compare, result)
    return result


if __name__ == "__main__":
    run_stage("compare", run)
