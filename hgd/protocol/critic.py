"""ThriftyDAgger's risk critic before epoch i's rollouts (the pipeline's critic stage), as the
reference orders it: after N_i is trained, N_i drives robot.novice_episodes episodes alone, each the
first robot.success_horizon = 175 steps of a road (the reference's test_agent: num_test_episodes = 10
episodes of at most MAX_EP_LEN = 175 steps, whose rollouts it adds to the critic's buffer,
thriftydagger.py:287-310, 469-474), then Q_R is trained on
D_BC, every step of this method's rollouts of epochs 1..i-1 and every novice-only episode so far
(the reference's QReplayBuffer: its offline demonstrations, every robot and expert transition,
and the test episodes of each iteration). Epoch i's gate reads that critic."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hgd.algorithms.critic import RiskCritic, Transitions, transitions
from hgd.algorithms.gates import NoviceOnlyGate
from hgd.algorithms.methods import method as get_method
from hgd.algorithms.records import Records
from hgd.algorithms.robot import RobotGateConfig
from hgd.algorithms.rollout import Episode, collect, derive_seed
from hgd.evaluation.config import EvalConfig
from hgd.evaluation.starts import RandomStarts
from hgd.novice.ensemble import Ensemble
from hgd.world.config import WorldConfig
from hgd.world.sim import WeaveSim

CRITIC_STREAM = 3  # the novice-only episodes' roads: derive_seed(derive_seed(seed, 3), epoch, j); the critic's seed


@dataclass
class CriticEpoch:
    critic: RiskCritic
    episodes: Records  # N_i's novice-only episodes of this epoch
    wall_time_s: float  # the critic's training alone (benchmarks/bench_critic.py sets it beside the novice's)


def novice_episodes(world: WorldConfig, novice: Ensemble, count: int, seed: int, epoch: int, *,
                    starts: str = "nominal", start_set: EvalConfig | None = None, steps: int | None = None) -> Records:
    """`count` drives by the novice alone, each at most `steps` steps (None: the whole road), from the
    starts the method's training rollouts use (protocol.starts): road j is
    derive_seed(derive_seed(seed, CRITIC_STREAM), epoch, j), apart from every training road."""
    base = derive_seed(seed, CRITIC_STREAM)
    if starts == "random":
        drawn = RandomStarts(world, start_set or EvalConfig(), base, epoch)
        episodes = [drawn[j]._replace(max_steps=steps) for j in range(count)]
    else:
        sim, episodes = WeaveSim(world=world), []
        for j in range(count):
            road = derive_seed(base, epoch, j)
            sim.reset(seed=road)  # the road and the lane-centre start collect's random-road mode would drive
            episodes.append(Episode(sim.layout, tuple(sim.state), road, steps))
    return collect(WeaveSim(world=world), None, NoviceOnlyGate(), novice, seed=seed, epoch=epoch, episodes=episodes)


def critic_data(parts: Sequence[Records], horizon: int) -> Transitions:
    """The transitions of every part (each its own rollouts), in order, success judged over `horizon` steps."""
    each = [transitions(p, horizon) for p in parts]
    return Transitions(*(np.concatenate(columns) for columns in zip(*each)))


def critic_epoch(world: WorldConfig, method: str, robot: RobotGateConfig, novice: Ensemble, epoch: int, seed: int, *,
                 seed_data: Records, history: Sequence[Records] = (), earlier_episodes: Sequence[Records] = (),
                 previous: RiskCritic | None = None, starts: str = "nominal",
                 start_set: EvalConfig | None = None) -> CriticEpoch:
    """Q_R for epoch `epoch` of `method`: N_i (`novice`) drives its novice-only episodes, then the critic
    trains on D_BC, `history` (the method's rollouts of epochs 1..i-1), `earlier_episodes` (the novice-only
    episodes of epochs 1..i-1) and this epoch's, its targets from `previous` (epoch i-1's critic)."""
    from hgd.algorithms.critic_training import train_critic  # torch only to train

    episodes = novice_episodes(world, novice, robot.novice_episodes, seed, epoch, starts=starts, start_set=start_set,
                               steps=robot.success_horizon)
    data = critic_data([seed_data, *history, *earlier_episodes, episodes], robot.success_horizon)
    next_actions = np.asarray(novice.act(data.next_obs), np.float32)
    critic_seed = derive_seed(seed, get_method(method).stream, epoch, CRITIC_STREAM) % (2**31)
    critic, wall = train_critic(data, next_actions, robot, critic_seed, previous)
    return CriticEpoch(critic, episodes, wall)
