"""Behavioural cloning with a peer library on hgd's D_BC, judged by hgd's own test drives.

    python docs/peer_bc.py                       # D_BC collected here (3,000 labels), 2 test layouts
    python docs/peer_bc.py --labels 10000 --layouts 8 --dataset outputs/seed/datasets/seed_1.npz

1. D_BC: an hgd records file (--dataset, e.g. the seed stage's output; its world must be the
   one given here, the paper's WorldConfig() by default) or collected here with
   hgd.protocol.collect_seed_data (pi_H under the `human` preset drives alone).
2. A policy obs -> action: imitation's BC trained on hgd.export.to_transitions(D_BC) if imitation
   is installed. imitation 1.0.1 pins gymnasium 0.29 and hgd needs gymnasium >= 1.0, so pip
   cannot install it with its pins; scripts/setup.sh installs it (and stable-baselines3) with
   --no-deps. Where it is missing the script says so and uses a stand-in instead, a
   k-nearest-neighbour regressor on the same arrays (hgd.export.transition_arrays).
3. The evaluation: hgd.wrappers.AsNovice(policy) (doubt 0) drives the learning curve's fixed
   episodes (hgd.evaluation.driving.curve_episodes: the same roads and starts every policy
   meets), and summarise reports collision and departure rates per metre, stalls and
   progress; pi_H drives the same episodes for reference. Any obs -> action callable can be
   judged this way.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from hgd.algorithms.records import Records
from hgd.evaluation.config import EvalConfig
from hgd.evaluation.driving import curve_episodes, drive_episodes, summarise
from hgd.export import to_transitions, transition_arrays
from hgd.protocol import ExpertSetup, collect_seed_data, make_expert
from hgd.world.config import WorldConfig
from hgd.wrappers import AsNovice

Policy = Callable[[np.ndarray], np.ndarray]


def knn_policy(d_bc: Records, k: int = 5) -> Policy:
    """The stand-in: the mean label of the k nearest labelled observations (each feature scaled
    by its spread in D_BC). Numpy only and no training; a linear least-squares fit, the simplest
    alternative, cannot weave at all (it leaves the road within metres)."""
    a = transition_arrays(d_bc)
    mean, scale = a.obs.mean(axis=0), a.obs.std(axis=0) + 1e-9
    points = (a.obs - mean) / scale
    k = min(k, len(points))

    def policy(obs: np.ndarray) -> np.ndarray:
        distances = (((points - (np.asarray(obs) - mean) / scale) ** 2).sum(axis=1))
        return a.acts[np.argpartition(distances, k - 1)[:k]].mean(axis=0)

    return policy


def imitation_bc(d_bc: Records, world: WorldConfig, epochs: int, seed: int) -> Policy:
    """imitation's BC (an MLP policy) on to_transitions(D_BC)."""
    import gymnasium as gym
    from imitation.algorithms import bc

    import hgd  # noqa: F401  (registers hgd/Weave-v0)

    env = gym.make("hgd/Weave-v0", world=world)
    trainer = bc.BC(observation_space=env.observation_space, action_space=env.action_space,
                    demonstrations=to_transitions(d_bc), rng=np.random.default_rng(seed))
    trainer.train(n_epochs=epochs)
    return deterministic(trainer.policy)


def deterministic(policy: object, transform: Callable[[np.ndarray], np.ndarray] | None = None) -> Policy:
    """obs -> action of a stable-baselines3 policy (imitation's BC's), its mean action (no sampling);
    `transform` maps hgd's observation to the one the policy was trained on first."""
    def act(obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        return policy.predict(x if transform is None else transform(x), deterministic=True)[0]

    return act


def as_driver(policy: Policy | object) -> object:
    """What hgd's evaluation drives: an obs -> action callable as hgd.wrappers.AsNovice (doubt 0); an hgd
    novice (act_and_doubt) or expert (act) as it is."""
    known = hasattr(policy, "act") or hasattr(policy, "act_and_doubt")
    return AsNovice(policy) if callable(policy) and not known else policy


def evaluate(policy: Policy | object, world: WorldConfig, config: EvalConfig) -> dict:
    """summarise of `policy` (an obs -> action callable, or an hgd novice / expert) on the curve episodes."""
    episodes = curve_episodes(world, config)
    return summarise(drive_episodes(as_driver(policy), world, episodes), world, config, episodes)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dataset", type=Path, help="an hgd records file holding D_BC (default: collect it here)")
    parser.add_argument("--labels", type=int, default=3000, help="labels of D_BC when collected here")
    parser.add_argument("--seed", type=int, default=1, help="training seed (D_BC's roads, BC's generator)")
    parser.add_argument("--layouts", type=int, default=2, help="test layouts (the paper: 8)")
    parser.add_argument("--epochs", type=int, default=5, help="imitation's BC epochs")
    parser.add_argument("--road-length", type=float, default=WorldConfig().road_length, help="m of road")
    args = parser.parse_args(argv)

    world = dataclasses.replace(WorldConfig(), road_length=args.road_length)
    config = dataclasses.replace(EvalConfig(), curve_starts=args.layouts)
    if args.dataset is not None:
        d_bc = Records.from_bytes(args.dataset.read_bytes(), source=str(args.dataset)).labelled_only()
    else:
        d_bc = collect_seed_data(world, ExpertSetup(), args.labels, args.seed)
    print(f"D_BC: {d_bc.n_labels} labels in {d_bc.summary()['rollouts']} rollouts")

    if importlib.util.find_spec("imitation") is not None:
        name, policy = "imitation BC", imitation_bc(d_bc, world, args.epochs, args.seed)
    else:
        print("imitation is not installed (imitation 1.0.1 needs gymnasium 0.29, hgd gymnasium >= 1.0): "
              "using a 5-nearest-neighbour policy on the same arrays as the stand-in")
        name, policy = "5-nearest neighbours", knn_policy(d_bc)

    rows = [(name, evaluate(policy, world, config)), ("pi_H (human preset)", evaluate(make_expert(world, ExpertSetup()),
                                                                                      world, config))]
    keys = ("collision_rate", "departure_rate", "stalls", "metres", "progress")
    print(f"{'policy':24s}" + "".join(f"{k:>16s}" for k in keys))
    for label, summary in rows:
        print(f"{label:24s}" + "".join(f"{summary[k]:16.4g}" for k in keys))
    return 0


if __name__ == "__main__":
    sys.exit(main())
