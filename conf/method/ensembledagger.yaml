# EnsembleDAgger (Menda et al. 2019): the novice acts while its doubt <= robot.tau_doubt and it agrees
# with the expert within robot.tau_discrepancy; otherwise the expert acts and is labelled.
# Settings: the root config's robot section (hgd.algorithms.gates.RobotGateConfig).
name: ensembledagger
