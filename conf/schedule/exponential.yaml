# @package methods.dagger.schedule
# beta_i = initial * decay^(i-1): the paper's 0.85, x0.85 per epoch (hgd.algorithms.schedules.ExponentialSchedule)
kind: exponential
