"""R5 (the paper's hypothesis): does DAgger's instability come from labels degraded under shared control?

For every DAgger rollout step of a finished main job (outputs/, all seeds and epochs), compares the
simulated human's label with what pi_H (the scripted expert, no human imperfections) would command
in the same state, split by whether the human's command was executed that step; BC's labels (always
executed) and HG-DAgger's are the references. Then drives each DAgger novice N_2..N_6 of seed 1 on
the first test episode and prints how long it stays on the road and its mean |steering|.

    python benchmarks/diagnose_dagger.py [outputs]

`starts` mode: at the test drives' start states (random in S, the same for every method) of one or
more finished jobs (a study condition's folder), how far each method's final aggregate D lies from
them (nearest-neighbour distance in observation space normalised by D_BC's spread), what D's 20
nearest labels say there against pi_H's own command, and what each novice N_1..N_6 commands there
(|novice - pi_H| steering, doubt), beside the share of D's rows off the road:

    python benchmarks/diagnose_dagger.py starts DIR [DIR ...] [seed=1]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from hgd.algorithms.records import Records
from hgd.evaluation.config import EvalConfig
from hgd.evaluation.driving import drive_episodes, final_episodes, fixed_episodes
from hgd.experts.scripted import ScriptedExpert
from hgd.novice.ensemble import Ensemble
from hgd.world.config import WorldConfig
from hgd.world.layout import random_layout


def label_deviation(records: Records, expert: ScriptedExpert, world: WorldConfig) -> np.ndarray:
    layouts: dict[int, object] = {}
    out = np.empty(len(records.obs))
    for k in range(len(records.obs)):
        seed = int(records.seed[k])
        if seed not in layouts:
            layouts[seed] = random_layout(world, np.random.default_rng(seed))
        out[k] = abs(float(records.expert_action[k, 0]) - expert.act(tuple(records.state[k]), layouts[seed])[0])
    return out


def _records(path: Path) -> Records:
    return Records.from_bytes(path.read_bytes())


FEATURES = ("y", "theta", "speed", "l_left", "l_right", "d_left", "d_right")


def start_states(world: WorldConfig, n: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """(observations, pi_H's steering) at n random starts in S drawn as the test drives' are
    (eval.starts=random, kept when the expert drives 10 s from them), on layouts of their own."""
    from hgd.world.observation import observe

    expert = ScriptedExpert(world)
    episodes = fixed_episodes(world, EvalConfig(), n, EvalConfig().layout_seed + 7)
    obs = np.concatenate([observe(np.array([e.start]), e.layout) for e in episodes])
    return obs, np.array([expert.act(tuple(e.start), e.layout)[0] for e in episodes])


def starts_table(roots: list[Path], seed: int) -> None:
    from scipy.spatial import cKDTree

    world = WorldConfig()
    x, pi_h = start_states(world)
    sd = x.std(0)  # distances in units of the starts' own spread per feature
    print("| job | method | D rows | D speed sd (m/s) | NN distance to the starts (median, p90) | "
          "20-NN label − π_H (rad) | |N_i − π_H| steering at the starts, i = 1..6 (rad) | N_6 with speed set to D's median "
          "| N_6 with theta clipped to D's p1–p99 | doubt at the starts, N_6 |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for root in roots:
        for m in ("bc", "dagger", "hgdagger"):
            if not (root / m).exists():
                continue
            d = _records(root / m / "epoch_5" / "datasets" / f"seed_{seed}.npz").labelled_only()
            tree = cKDTree(d.obs / sd)
            dist, idx = tree.query(x / sd, k=20)
            nn_label = d.expert_action[idx, 0].mean(axis=1)
            errors, at_median, slope = [], [], []
            for i in range(6):
                path = root / ("seed/novices" if i == 0 else f"{m}/epoch_{i}/novices") / f"seed_{seed}.safetensors"
                novice = Ensemble.from_bytes(path.read_bytes())
                action, doubt = novice.act_and_doubt(x)
                errors.append(f"{np.abs(action[:, 0] - pi_h).mean():.3f}")
                speeds = {v: x.copy() for v in (4.0, 5.0, float(np.median(d.obs[:, 2])))}
                for v, o in speeds.items():
                    o[:, 2] = v
                at_median.append(f"{np.abs(novice.act(speeds[float(np.median(d.obs[:, 2]))])[:, 0] - pi_h).mean():.3f}")
                slope.append(f"{np.abs(novice.act(speeds[5.0])[:, 0] - novice.act(speeds[4.0])[:, 0]).mean():.3f}")
            rows.append((root.name, m, novice.normalisation["obs_std"][2], at_median, slope))
            fixed_speed, clipped_theta = x.copy(), x.copy()
            fixed_speed[:, 2] = np.median(d.obs[:, 2])
            clipped_theta[:, 1] = np.clip(x[:, 1], *np.quantile(d.obs[:, 1], [0.01, 0.99]))
            e_speed, e_theta = (np.abs(novice.act(v)[:, 0] - pi_h).mean() for v in (fixed_speed, clipped_theta))
            print(f"| {root.name} | {m} | {len(d)} | {d.obs[:, 2].std():.3f} | {np.median(dist[:, 0]):.2f}, "
                  f"{np.quantile(dist[:, 0], 0.9):.2f} | {np.abs(nn_label - pi_h).mean():.3f} | {' '.join(errors)} | "
                  f"{e_speed:.3f} | {e_theta:.3f} | {np.median(doubt):.3g} |")
    print("\n| job | method | speed's obs_std in N_6 | |N_i − π_H| with speed set to D's median, i = 1..6 | "
          "|steer(5 m/s) − steer(4 m/s)|, i = 1..6 (rad) |\n|---|---|---|---|---|")
    for name, m, std, at_median, slope in rows:
        print(f"| {name} | {m} | {std:.3g} | {' '.join(at_median)} | {' '.join(slope)} |")
    print(f"\n{len(x)} random starts in S (seed {seed}); π_H steering there: mean |·| {np.abs(pi_h).mean():.3f} rad; "
          f"their spread per feature: {dict(zip(FEATURES, np.round(sd, 3)))}")


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "starts":
        seeds = [int(a.split("=", 1)[1]) for a in sys.argv[2:] if a.startswith("seed=")] or [1]
        starts_table([Path(a) for a in sys.argv[2:] if not a.startswith("seed=")], seeds[0])
        return
    root = Path(sys.argv[1] if len(sys.argv) > 1 else "outputs")
    world = WorldConfig()
    expert = ScriptedExpert(world)
    print("| method | epoch | label − π_H steering, executed (rad) | not executed (rad) | expert share |")
    print("|---|---|---|---|---|")
    for m in ("bc", "dagger", "hgdagger"):
        for i in range(1, 6):
            executed, not_executed, share = [], [], []
            for path in sorted((root / m / f"epoch_{i}" / "rollouts").glob("seed_*.npz")):
                r = Records.from_bytes(path.read_bytes())
                dev = label_deviation(r, expert, world)
                executed.append(dev[r.labelled & r.expert_in_control])
                not_executed.append(dev[r.labelled & ~r.expert_in_control])
                share.append(r.expert_in_control.mean())
            a, b = np.concatenate(executed), np.concatenate(not_executed)
            print(f"| {m} | {i} | {a.mean():.4f} (n={a.size}) | {b.mean() if b.size else float('nan'):.4f} (n={b.size}) | "
                  f"{np.mean(share):.2f} |")
    episode = final_episodes(world, EvalConfig())[:1]
    print("\nDAgger's novices of seed 1 on the first test episode:")
    for i in range(0, 6):
        path = root / ("seed/novices" if i == 0 else f"dagger/epoch_{i}/novices") / "seed_1.safetensors"
        drive = drive_episodes(Ensemble.from_bytes(path.read_bytes()), world, episode)
        print(f"  N_{i + 1}: {len(drive.obs)} steps before the drive ended, mean |steering| "
              f"{np.abs(drive.executed_action[:, 0]).mean():.3f} rad, departures {int(drive.departure_start.sum())}")


if __name__ == "__main__":
    main()
