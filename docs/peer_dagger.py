"""DAgger cross-checked against a peer: imitation's DAggerTrainer + BC beside hgd's DAgger, on the paper protocol.

    python docs/peer_dagger.py --seeds 1 2 3 --out docs/results/peer_dagger.json
    python docs/peer_dagger.py --seeds 1 --seed-labels 600 --labels 150 --epochs 2 --starts 3   # a tiny protocol

For each training seed S, in one process (both wall times from the same run on the same machine):

1. D_BC: hgd.protocol.collect_seed_data, the pipeline's seed stage (params.yaml's protocol.seed_labels, its
   expert), shared by both methods and timed apart.
2. Ours: N_1 <- hgd.protocol.train_novice on D_BC with the pipeline's ensemble seed, then
   hgd.protocol.run_method(dagger): the pipeline's train and rollout stages as a loop. Wall time: N_1 + epochs.
3. imitation's: DAggerTrainer with bc.BC (FeedForward32Policy: one 7-32-32-2 tanh MLP, the novice's member
   shape); round 0 is D_BC (its trajectories written as the round's demos), rounds i = 1..K each collect
   protocol.labels_per_epoch labelled steps with imitation's InteractiveTrajectoryCollector on
   ExpertLabels(SeededEpisodes(hgd/Weave-v0, seed=S, epoch=i)) (the roads and the simulated person of our
   epoch i, told each step whether its label was executed), beta_i = ExponentialBetaSchedule(0.85)(i) =
   0.85**i (= the paper's 0.85 x 0.85**(i - 1)), then extend_and_update (BC on every demo so far).
   Wall time: rounds 0..K.
4. Both final policies drive the pipeline evaluate stage's test drives (hgd.evaluation.driving.driving_performance
   on start_episodes: eval.final.starts starts, eval.drive_s each); ours is also checked against the committed
   outputs/report/results.json (methods.dagger.final.<key>.per_seed) where the seed is there.

What differs from our DAgger (README "DAgger cross-checked against imitation" tables each):
- the learner: one Gaussian MLP policy trained by imitation's BC (negative log-likelihood - 1e-3 x entropy,
  Adam lr 1e-3, batch 32, --bc-epochs passes per round, no validation split or early stopping), warm-started
  from the previous round (DAggerTrainer fine-tunes), where ours refits a 5-member bootstrapped ensemble of the
  same MLP from scratch each epoch on MSE to early stopping;
- its rollouts execute a sample of that Gaussian (imitation's collector calls policy.predict(obs), sampling),
  ours the ensemble's mean; the test drives take imitation's mean action (deterministic=True);
- its inputs: hgd's observation mapped to [-1, 1] by each feature's physical range
  (hgd.world.observation.feature_ranges, `scaled` here), the range our novice divides by (ours centres on D's
  mean, here the range's middle: a fixed map, the same for every round);
- the budget: imitation saves a trajectory only when its episode ends, so the round's env ends its episode
  (truncated) at the protocol.labels_per_epoch-th step (`Budget`), where our collect stops mid-road.
Every step of a round is labelled and aggregated in both, the coin is per step in both (P(expert) = beta_i),
and the expert and the roads are the same; the coins' random streams differ.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from peer_bc import as_driver, deterministic  # noqa: E402  (docs/peer_bc.py beside this file)

from hgd.algorithms.records import Records  # noqa: E402
from hgd.algorithms.schedules import ExponentialSchedule  # noqa: E402
from hgd.errors import ConfigError  # noqa: E402
from hgd.evaluation.driving import driving_performance, start_episodes  # noqa: E402
from hgd.export import minari_episodes  # noqa: E402
from hgd.protocol import RunConfig, collect_seed_data, run_method, train_novice, training_seed  # noqa: E402
from hgd.world.config import WorldConfig  # noqa: E402
from hgd.world.observation import feature_ranges  # noqa: E402

#: The figures compared (driving.summarise's keys); the JSON keeps each method's whole summary per seed.
KEYS = ("collision_rate", "departure_rate", "collisions", "departures", "progress", "metres", "stall_rate")
RESULTS = Path(__file__).resolve().parent.parent / "outputs" / "report" / "results.json"


def scaler(world: WorldConfig):
    """(scale, middle, half): scale(obs) = (obs - middle) / half, float32, each feature's physical range
    (hgd.world.observation.feature_ranges) mapped onto [-1, 1]."""
    low, high = feature_ranges(world)
    middle, half = ((high + low) / 2).astype(np.float32), ((high - low) / 2).astype(np.float32)
    return lambda obs: ((np.asarray(obs, dtype=np.float32) - middle) / half).astype(np.float32), middle, half


def weave_venv(world: WorldConfig, setup: Any, seed: int, epoch: int, budget: int | None):
    """A one-env VecEnv of hgd/Weave-v0 on the roads of `epoch` for training seed `seed`, labelled by the
    simulated person of `setup`, its observations `scaled`, its episode cut at the budget-th step."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    import hgd  # noqa: F401  (registers hgd/Weave-v0)
    from hgd.wrappers import ExpertLabels, SeededEpisodes

    scale, middle, half = scaler(world)

    class Budget(gym.Wrapper):
        """Truncates the episode at the `budget`-th step since the env was built (imitation saves only
        finished episodes; our collect stops mid-road at the budget)."""

        def __init__(self, env: gym.Env) -> None:
            super().__init__(env)
            self.steps = 0

        def step(self, action: Any):
            obs, reward, terminated, truncated, info = self.env.step(action)
            self.steps += 1
            return obs, reward, terminated, truncated or (budget is not None and self.steps >= budget), info

    class Scaled(gym.ObservationWrapper):
        def __init__(self, env: gym.Env) -> None:
            super().__init__(env)
            self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=middle.shape, dtype=np.float32)

        def observation(self, observation: np.ndarray) -> np.ndarray:
            return scale(observation)

    def make() -> gym.Env:
        env = gym.make("hgd/Weave-v0", world=world)
        return Scaled(Budget(ExpertLabels(SeededEpisodes(env, seed=seed, epoch=epoch), human=setup.human,
                                          driver=setup.driver)))

    return DummyVecEnv([make])


def d_bc_trajectories(d_bc: Records, world: WorldConfig) -> list:
    """imitation Trajectories of D_BC (one a rollout, its labels as actions, observations `scaled`)."""
    from imitation.data import types

    scale = scaler(world)[0]
    return [types.Trajectory(obs=scale(e.observations), acts=e.actions.astype(np.float32), infos=None, terminal=True)
            for e in minari_episodes(d_bc, actions="expert")]


class PeerRun(NamedTuple):
    policy: Any  # obs -> the final policy's mean action, on hgd's observation
    labels: list[int]  # |D| after each round (0: D_BC)
    demos: list[list[Any]]  # each round's imitation Trajectories (observations `scaled`), in imitation's order


def imitation_dagger(d_bc: Records, world: WorldConfig, setup: Any, epochs: int, labels: int, decay: float,
                     seed: int, bc_epochs: int) -> PeerRun:
    """imitation's DAgger from D_BC (round 0) through `epochs` rounds of `labels` labels."""
    import datasets
    import torch
    from imitation.algorithms import bc, dagger
    from imitation.data import serialize
    from imitation.util import logger

    datasets.disable_progress_bars()  # serialize.save writes each round's demos as a datasets file
    warnings.filterwarnings("ignore", "Converting a tensor with requires_grad", UserWarning)  # imitation's BC log
    warnings.filterwarnings("ignore", "keys will default to True", DeprecationWarning)  # jsonpickle in serialize
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    quiet = logger.configure(folder=None, format_strs=[])
    venv = weave_venv(world, setup, seed, 0, None)
    learner = bc.BC(observation_space=venv.observation_space, action_space=venv.action_space, rng=rng,
                    custom_logger=quiet)
    counts = []
    with tempfile.TemporaryDirectory(prefix="peer_dagger_") as scratch:
        trainer = dagger.DAggerTrainer(venv=venv, scratch_dir=scratch, rng=rng, bc_trainer=learner,
                                       beta_schedule=dagger.ExponentialBetaSchedule(decay), custom_logger=quiet)
        for k, trajectory in enumerate(d_bc_trajectories(d_bc, world)):  # one a file: DAggerTrainer reads
            serialize.save(Path(scratch) / "demos" / "round-000" / f"d_bc-{k:05d}.npz", [trajectory])  # each one's first
        train = {"n_epochs": bc_epochs, "log_rollouts_venv": None, "progress_bar": False}
        trainer.extend_and_update(train)  # round 0: N_1 on D_BC
        counts.append(sum(len(t.acts) for t in trainer._all_demos))
        for i in range(1, epochs + 1):
            trainer.venv = weave_venv(world, setup, seed, i, labels)
            collector = trainer.create_trajectory_collector()  # beta = decay ** i
            collector.reset()
            for _ in range(labels):
                label = np.asarray(collector.get_attr("expert_label"), dtype=np.float64)  # pi_H's float64 pair
                collector.step(label)
            trainer.extend_and_update(train)
            counts.append(sum(len(t.acts) for t in trainer._all_demos))
    # DAggerTrainer's aggregate: rounds 0..K in order, each round's files sorted by name (within a round by
    # a random id imitation draws, not by time)
    return PeerRun(deterministic(trainer.policy, scaler(world)[0]), counts, _per_round(trainer._all_demos, counts))


def _per_round(demos: list, counts: list[int]) -> list[list]:
    """demos split where the cumulative label counts of the rounds end."""
    out, start, total = [], 0, 0
    for end_labels in counts:
        end = start
        while total < end_labels:
            total += len(demos[end].acts)
            end += 1
        out.append(demos[start:end])
        start = end
    return out


def peer_decay(schedule: Any) -> float:
    """The decay d of imitation's ExponentialBetaSchedule(d) (beta of round i = d**i) that gives `schedule`'s
    beta_i: the paper's exponential schedule with initial = decay (0.85, 0.85); ConfigError otherwise."""
    if not (isinstance(schedule, ExponentialSchedule) and schedule.initial == schedule.decay):
        raise ConfigError(f"methods.dagger.schedule: imitation's ExponentialBetaSchedule gives beta_i = d**i, "
                          f"an exponential schedule with initial = decay; got {schedule}")
    return schedule.decay


def committed(seed: int) -> dict[str, float] | None:
    """Our DAgger's committed final figures of `seed` (results.json), None where the seed is not there."""
    if not RESULTS.exists():
        return None
    results = json.loads(RESULTS.read_text())
    final, seeds = results["methods"]["dagger"]["final"], results["seeds"]
    if seed not in seeds:
        return None
    j = seeds.index(seed)
    return {k: final[k]["per_seed"][j] for k in KEYS}


def run_seed(cfg: Any, seed: int, bc_epochs: int, paper: bool) -> dict[str, Any]:
    """Both methods on training seed `seed`; paper: cfg is params.yaml's own (ours is then checked against
    the committed figures)."""
    from pipeline.base import config as C

    world, setup, protocol, ev = C.world(cfg), C.expert_setup(cfg), C.protocol(cfg), C.evaluation(cfg)
    method, ensemble = C.method_setup(cfg, "dagger"), C.ensemble(cfg)
    schedule = method.schedule
    t0 = time.perf_counter()
    d_bc = collect_seed_data(world, setup, protocol.seed_labels, seed, max_steps=protocol.max_seed_steps)
    seed_s = time.perf_counter() - t0

    t0 = time.perf_counter()
    first, _ = train_novice(d_bc, dataclasses.replace(ensemble, seed=training_seed(seed, None, 0)), world=world)
    ours = run_method(RunConfig(world, setup, protocol, seed, ensemble, ev), method, d_bc, first)
    ours_s = time.perf_counter() - t0

    t0 = time.perf_counter()
    theirs = imitation_dagger(d_bc, world, setup, protocol.epochs, protocol.labels_per_epoch, peer_decay(schedule),
                              seed, bc_epochs)
    theirs_s = time.perf_counter() - t0

    episodes = start_episodes(world, ev)
    t0 = time.perf_counter()
    ours_final = driving_performance(ours.novices[-1], world, episodes, ev)[0]
    theirs_final = driving_performance(as_driver(theirs.policy), world, episodes, ev)[0]
    eval_s = time.perf_counter() - t0
    reference = committed(seed) if paper else None
    return {"seed": seed, "d_bc_labels": d_bc.n_labels, "d_bc_s": round(seed_s, 2), "evaluation_s": round(eval_s, 2),
            "ours": {"wall_s": round(ours_s, 2), "labels": ours.label_counts, "final": ours_final,
                     "matches_committed": None if reference is None else
                     all(reference[k] == ours_final[k] for k in KEYS)},
            "imitation": {"wall_s": round(theirs_s, 2), "labels": theirs.labels, "final": theirs_final}}


def mean_of(rows: list[dict], who: str, key: str) -> float | None:
    values = [r[who]["final"][key] if key != "wall_s" else r[who]["wall_s"] for r in rows]
    values = [v for v in values if v is not None]
    return statistics.fmean(values) if values else None


def main(argv: list[str] | None = None) -> int:
    from pipeline.base import config as C

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=None, help="training seeds (default: params.yaml's)")
    parser.add_argument("--bc-epochs", type=int, default=4, help="imitation's BC passes per round "
                                                                 "(DAggerTrainer.DEFAULT_N_EPOCHS = 4)")
    parser.add_argument("--seed-labels", type=int, help="|D_BC| (default: protocol.seed_labels)")
    parser.add_argument("--labels", type=int, help="labels per epoch (default: protocol.labels_per_epoch)")
    parser.add_argument("--epochs", type=int, help="K (default: protocol.epochs)")
    parser.add_argument("--starts", type=int, help="test starts (default: eval.final.starts)")
    parser.add_argument("--out", type=Path, help="write the comparison here as JSON")
    args = parser.parse_args(argv)

    overrides = [f"protocol.{k}={v}" for k, v in (("seed_labels", args.seed_labels), ("labels_per_epoch", args.labels),
                                                  ("epochs", args.epochs)) if v is not None]
    overrides += [f"eval.final.starts={args.starts}", f"eval.curve_starts={min(args.starts, 40)}"] if args.starts else []
    cfg = C.load_params(overrides=overrides)
    seeds = args.seeds or list(C.protocol(cfg).seeds)
    import torch
    torch.set_num_threads(1)  # as the pipeline's stages (one BLAS thread each); the same for both methods

    rows: list[dict] = []
    command = "python docs/peer_dagger.py " + " ".join(sys.argv[1:] if argv is None else argv)
    for seed in seeds:
        rows.append(run_seed(cfg, seed, args.bc_epochs, paper=not overrides))
        r = rows[-1]
        print(f"seed {seed}: ours {r['ours']['wall_s']:.1f} s, imitation {r['imitation']['wall_s']:.1f} s; "
              + "; ".join(f"{k} {r['ours']['final'][k]:.4g} / {r['imitation']['final'][k]:.4g}"
                          for k in ("collision_rate", "departure_rate", "progress")), flush=True)
        means = {who: {k: mean_of(rows, who, k) for k in (*KEYS, "wall_s")} for who in ("ours", "imitation")}
        if args.out is not None:  # after every seed, so that a run cut short keeps the seeds it finished
            out = {"command": command, "overrides": overrides, "bc_epochs": args.bc_epochs, "torch_threads": 1,
                   "seeds": [row["seed"] for row in rows], "seeds_asked": seeds, "mean": means, "per_seed": rows}
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    print(f"{'mean':8s}" + "".join(f"{k:>16s}" for k in (*KEYS, "wall_s")))
    for who in ("ours", "imitation"):
        print(f"{who:8s}" + "".join(f"{means[who][k]:16.4g}" for k in (*KEYS, "wall_s")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
