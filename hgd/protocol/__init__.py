"""The paper's protocol as one function per pipeline stage (Algorithm 1).

seed        D_BC: the expert drives alone                      collect_seed_data
permitted   P fitted to the expert's own driving on D_BC       fit_gate
train       N_i <- ensemble fit on the aggregate               train_novice
rollout     D_i, I_i with method's gate and N_i               rollout_epoch
aggregate   D <- D_BC u D_1 u ... u D_i                        aggregate
threshold   tau <- mean of the final 25 % of I                 fit_threshold

Every function takes plain dataclasses and arrays and returns records, models or
numbers: no paths, no Hydra, no tracking. Three modules, one job each:
  config  the settings: ExpertSetup (who labels), MethodSetup, ProtocolConfig (sizes, seeds)
  steps   one function per pipeline stage (above) and the factories of the expert and the gate
  loop    run_method: one method's epochs in process as a loop over run_epoch (library users,
          the benchmark and the tests use it; the pipeline's stages run the same steps)
"""

from hgd.protocol.config import (
    MAX_SEEDS,
    MAX_STEPS,
    ExpertSetup,
    MethodSetup,
    ProtocolConfig,
    RunConfig,
)
from hgd.protocol.loop import Epoch, MethodRun, run_epoch, run_method
from hgd.protocol.steps import (
    EPOCH_STEPS,
    Progress,
    aggregate,
    collect_seed_data,
    fit_gate,
    interventions_per_metre,
    make_expert,
    make_gate,
    rollout_epoch,
    threshold_of,
    train_novice,
    training_seed,
)

__all__ = ["EPOCH_STEPS", "Epoch", "RunConfig", "ExpertSetup", "MAX_SEEDS", "MAX_STEPS", "MethodRun", "MethodSetup", "Progress", "ProtocolConfig", "aggregate", "collect_seed_data", "fit_gate", "interventions_per_metre", "make_expert", "make_gate", "rollout_epoch", "run_epoch", "run_method", "threshold_of", "train_novice", "training_seed"]
