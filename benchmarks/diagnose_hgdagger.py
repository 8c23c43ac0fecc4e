"""HG-DAgger's N_2 dip: are the recovery labels averaged away by D_BC's lane keeping?

The hypothesis (issue 11): D_1's recovery labels come from mid-lane-change states; D_BC holds
lane-keeping labels from states nearby; a novice trained on D_BC u D_1 commands something between
the two, too weak to finish the recovery, and rides the lane line.

For each training seed of a finished job (a study condition's folder, or outputs/ after
`dvc checkout`), at every recovery label of epoch i (HG-DAgger's labels of rollout epoch i):

  conflict   the share of those labels whose 20 nearest D_BC states (observation space scaled by
             D_BC u D_i's spread) carry a mean steering label of the other sign, by more than 0.05 rad
  gap        median |recovery label - those neighbours' mean label| (rad)
  a          where the two disagree by more than 0.05 rad, the least-squares weight of N_{i+1}'s
             steering on the recovery label against the neighbours' label: N = a label + (1 - a)
             neighbours (1: the recovery is learnt; 0.5: an average; 0: lane keeping wins)
  error      median |N_{i+1} - recovery label| and |N_i - recovery label| (rad)
  spill      median |N - D_BC's label| at those D_BC neighbours, for N_{i+1} and N_i (rad): does
             learning the recovery change the lane keeping next to it?
  collisions N_{i+1}'s learning-curve collision rate (collisions /m; eval/hgdagger/seed_s/curve.json)

    python benchmarks/diagnose_hgdagger.py DIR [DIR ...] [epochs=1,2]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from hgd.algorithms.records import Records
from hgd.novice.ensemble import Ensemble

K = 20
OPPOSITE = 0.05  # rad: a neighbours' mean on the other side of zero by more than this counts as conflict


def _records(path: Path) -> Records:
    return Records.from_bytes(path.read_bytes())


def _novice(path: Path) -> Ensemble:
    return Ensemble.from_bytes(path.read_bytes())


def epoch_row(root: Path, seed: int, epoch: int) -> dict | None:
    bc = _records(root / "seed" / "datasets" / f"seed_{seed}.npz").labelled_only()
    rollout_path = root / "hgdagger" / f"epoch_{epoch}" / "rollouts" / f"seed_{seed}.npz"
    if not rollout_path.exists():
        return None
    new = _records(rollout_path).labelled_only()
    if len(new) < K:
        return {"labels": len(new)}
    before = _novice(root / ("seed" if epoch == 1 else f"hgdagger/epoch_{epoch - 1}") / "novices"
                     / f"seed_{seed}.safetensors")
    after = _novice(root / "hgdagger" / f"epoch_{epoch}" / "novices" / f"seed_{seed}.safetensors")
    scale = np.concatenate([bc.obs, new.obs]).std(0)
    scale[scale < 1e-6] = 1.0
    _, idx = cKDTree(bc.obs / scale).query(new.obs / scale, k=K)
    label, neighbours = new.expert_action[:, 0].astype(float), bc.expert_action[idx, 0].mean(axis=1)
    steer_after, steer_before = after.act(new.obs)[:, 0], before.act(new.obs)[:, 0]
    conflict = (np.sign(label) != np.sign(neighbours)) & (np.abs(neighbours) > OPPOSITE)
    d = label - neighbours
    far = np.abs(d) > OPPOSITE  # where the two sources disagree: which one does N_{i+1} follow?
    a = float(np.dot((steer_after - neighbours)[far], d[far]) / np.dot(d[far], d[far])) if far.any() else float("nan")
    near = np.unique(idx)  # D_BC's lane-keeping states next to the recovery labels: does the recovery spill over?
    bc_label = bc.expert_action[near, 0]
    return {"labels": len(new), "conflict": float(conflict.mean()), "gap": float(np.median(np.abs(d))), "a": a,
            "error_after": float(np.median(np.abs(steer_after - label))),
            "error_before": float(np.median(np.abs(steer_before - label))),
            "bc_after": float(np.median(np.abs(after.act(bc.obs[near])[:, 0] - bc_label))),
            "bc_before": float(np.median(np.abs(before.act(bc.obs[near])[:, 0] - bc_label)))}


def curve_collisions(root: Path, seed: int, novice_index: int) -> float | None:
    """N_{novice_index}'s collision rate on the learning curve's drives (eval/hgdagger/seed_s/curve.json)."""
    path = root / "eval" / "hgdagger" / f"seed_{seed}" / "curve.json"
    if not path.exists():
        return None
    curve = json.loads(path.read_text())
    return curve[novice_index - 1].get("collision_rate") if novice_index <= len(curve) else None


def main(argv: list[str]) -> None:
    args = dict(a.split("=", 1) for a in argv if "=" in a)
    roots = [Path(a) for a in argv if "=" not in a]
    if not roots:
        raise SystemExit(__doc__)
    epochs = [int(e) for e in args.get("epochs", "1,2").split(",")]
    print("| job | seed | epoch i | labels | conflict | gap (rad) | a | |N_{i+1} − label| | |N_i − label| "
          "| spill N_{i+1} | spill N_i | N_{i+1} collisions /m |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    summary: dict[int, list[dict]] = {e: [] for e in epochs}
    for root in roots:
        seeds = sorted(int(p.stem.split("_")[1]) for p in (root / "seed" / "datasets").glob("seed_*.npz"))
        for seed in seeds:
            for epoch in epochs:
                row = epoch_row(root, seed, epoch)
                if row is None or "a" not in row:
                    continue
                coll = curve_collisions(root, seed, epoch + 1)
                summary[epoch].append(row)
                print(f"| {root.name} | {seed} | {epoch} | {row['labels']:,} | {row['conflict']:.0%} | {row['gap']:.3f} "
                      f"| {row['a']:.2f} | {row['error_after']:.3f} | {row['error_before']:.3f} | {row['bc_after']:.3f} "
                      f"| {row['bc_before']:.3f} | "
                      f"{'–' if coll is None else f'{coll:.4f}'} |")
    for epoch, rows in summary.items():
        if rows:
            print(f"epoch {epoch}: median over {len(rows)} seed-jobs: conflict {np.median([r['conflict'] for r in rows]):.0%}, "
                  f"a {np.median([r['a'] for r in rows]):.2f}, |N_{{i+1}} − label| "
                  f"{np.median([r['error_after'] for r in rows]):.3f} rad")


if __name__ == "__main__":
    main(sys.argv[1:])
