# ThriftyDAgger-style (Hoque et al. 2021): the robot asks for help on novelty (doubt above the
# (1 - alpha) quantile of its doubts on D) or risk (a classifier of failures within
# risk_horizon_s), and hands back when its action and the expert's agree.
# Settings: methods.thriftydagger.robot (hgd.algorithms.gates.RobotGateConfig).
name: thriftydagger
