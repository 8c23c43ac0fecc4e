# EnsembleDAgger (Menda et al. 2019): the expert labels every visited state (DAgger's aggregation, the
# label budget counting them all); the novice acts while its doubt <= tau_d and it agrees with the
# expert within tau_c (by default each N_1's (1 - alpha) order statistic on held-out D_BC, at least
# tail_rows rows above it), otherwise the expert acts. Settings: methods.ensembledagger.robot
# (hgd.algorithms.robot.RobotGateConfig).
name: ensembledagger
