"""Stage `evaluate`: learning curve and driving performance of one method (python -m pipeline.evaluate method=M).

Learning curve (paper Figs. 3-4): every novice N_1 .. N_{K+1} of the method drives the
same fixed layouts without intervention; rates per metre against the labels it was
trained on. Driving performance (Table II): the final novice on other fixed layouts,
totals over the first eval.final_samples samples; its drives are kept for the
trajectory plots and the steering comparison.
"""

from __future__ import annotations

from hgd.evaluation.driving import driving_performance, fixed_layouts, learning_curve_point
from pipeline import config as C
from pipeline.artifacts import drives_to_bytes, read_novice, read_records, write_bytes, write_json
from pipeline.common import StageContext, run_stage

CURVE_KEYS = ("labels", "collision_rate", "departure_rate", "collision_rate_se", "departure_rate_se")


def run(ctx: StageContext, method: str) -> dict:
    cfg, layout = ctx.cfg, ctx.layout
    world, ev, epochs = C.world(cfg), C.evaluation(cfg), C.protocol(cfg).epochs
    owners = [(None, 0)] + [(method, i) for i in range(1, epochs + 1)]
    made_by = lambda i: "train (epoch=0)" if i == 0 else f"train (method={method} epoch={i})"  # noqa: E731
    novices = [read_novice(layout.novice(m, i), made_by(i)) for m, i in owners]
    labels = [read_records(layout.dataset(m, i), "seed" if i == 0 else f"aggregate (method={method} epoch={i})").n_labels
              for m, i in owners]

    curve_layouts = fixed_layouts(world, ev.curve_layouts, ev.layout_seed)
    curve = []
    with ctx.progress(len(novices) * len(curve_layouts), f"evaluate {method}: learning curve", unit="drive") as bar:
        for novice, n_labels in zip(novices, labels):
            point = learning_curve_point(novice, world, curve_layouts, progress=lambda k: bar.update(1))
            point = {"labels": n_labels, **{k: point[k] for k in CURVE_KEYS[1:]}, "metres": point["metres"]}
            curve.append(point)
            for key in ("collision_rate", "departure_rate"):
                ctx.log_series(f"curve.{method}.{key}", point[key], step=n_labels)

    final_layouts = fixed_layouts(world, ev.final_layouts, ev.layout_seed + 1)
    with ctx.progress(len(final_layouts), f"evaluate {method}: test drives", unit="drive") as bar:
        final, drives = driving_performance(novices[-1], world, final_layouts, ev.final_samples,
                                            progress=lambda k: bar.update(k - bar.n))
    out = layout.evaluation(method)
    write_json(out / "curve.json", curve)
    write_json(out / "final.json", final)
    write_bytes(out / "drives.npz", drives_to_bytes(drives))
    return {"final": final, "learning_curve_last": curve[-1], "labels_final": labels[-1]}


if __name__ == "__main__":
    run_stage("evaluate", run, takes=("method",))
