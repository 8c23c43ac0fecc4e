# @package methods.dagger.schedule
# beta falls linearly from initial (epoch 1) to final (last epoch): 0.85 to 0.15
# (hgd.algorithms.schedules.LinearSchedule)
kind: linear
