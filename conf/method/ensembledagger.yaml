# EnsembleDAgger (Menda et al. 2019): the novice acts while its doubt <= tau_doubt and it agrees
# with the expert within tau_discrepancy; otherwise the expert acts and is labelled.
# Settings: methods.ensembledagger.robot (defaults: hgd.algorithms.gates.RobotGateConfig).
name: ensembledagger
