# EnsembleDAgger (Menda et al. 2019): the novice acts while its doubt <= tau_d and it agrees with the
# expert within tau_c (by default each N_1's (1 - alpha) order statistic on held-out D_BC); otherwise
# the expert acts and is labelled. Settings: methods.ensembledagger.robot (hgd.algorithms.robot.RobotGateConfig).
name: ensembledagger
