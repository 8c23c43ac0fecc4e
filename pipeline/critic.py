"""Stage `critic`: ThriftyDAgger's risk critic for one epoch (python -m pipeline.critic method=M epoch=I).

N_i drives methods.<M>.robot.novice_episodes roads alone; then Q_R is trained by TD backups on D_BC,
the method's rollouts of epochs 1..i-1 and every novice-only episode so far, its target critics
carried over from epoch i-1's (hgd.protocol.critic). Writes, in the seed's critic folder,
critic.npz (the checkpoint: read without pickle) and episodes.npz (this epoch's novice-only episodes).
"""

from __future__ import annotations

from hgd.algorithms.methods import ALL_METHODS, Need
from hgd.algorithms.methods import method as get_method
from hgd.errors import ConfigError
from hgd.protocol.critic import critic_epoch
from pipeline.base import config as C
from pipeline.base.atomic import write_bytes
from pipeline.runner import StageContext, run_stage


def run(ctx: StageContext, method: str, epoch: int) -> dict:
    if Need.CRITIC not in get_method(method).needs:
        learners = [m for m in ALL_METHODS if Need.CRITIC in get_method(m).needs]
        raise ConfigError(f"pipeline.critic: method {method!r} learns no risk critic (only {', '.join(learners)} "
                          f"{'does' if len(learners) == 1 else 'do'})")
    if epoch < 1:
        raise ConfigError(f"pipeline.critic: epochs start at 1, got epoch={epoch}")
    cfg, layout = ctx.cfg, ctx.layout
    protocol, robot = C.protocol(cfg), C.method_setup(cfg, method).robot
    earlier = range(1, epoch)
    made = critic_epoch(C.world(cfg), method, robot, ctx.novice(method if epoch > 1 else None, epoch - 1), epoch,
                        cfg.seed, seed_data=ctx.dataset(None, 0), history=[ctx.rollout(method, j) for j in earlier],
                        earlier_episodes=[ctx.critic_episodes(method, j) for j in earlier],
                        previous=ctx.critic(method, epoch - 1) if epoch > 1 else None, starts=protocol.starts,
                        start_set=C.evaluation(cfg))
    write_bytes(layout.critic(method, epoch), made.critic.to_bytes())
    write_bytes(layout.critic_episodes(method, epoch), made.episodes.to_bytes())
    episodes = made.episodes.summary()
    return {**made.critic.report, "episode_steps": episodes["rows"], "episode_collisions": episodes["collisions"],
            "episode_departures": episodes["departures"]}


if __name__ == "__main__":
    run_stage("critic", run, takes=("method", "epoch"))
