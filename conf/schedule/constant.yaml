# @package methods.dagger.schedule
# beta_i = beta for every epoch (hgd.algorithms.schedules.ConstantSchedule: beta 0.5)
kind: constant
