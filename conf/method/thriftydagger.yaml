# ThriftyDAgger (Hoque et al. 2021, as its reference code): the robot asks for help on novelty (doubt
# above a quantile refit after every 175-step segment of a road, the reference's episode) or risk (a
# twin critic Q_R trained by TD backups on the reference's schedule, stage critic), and hands back when
# ||pi_N - pi_H||^2 is below its mean on D_BC and Q_R is high.
# Settings: methods.thriftydagger.robot (hgd.algorithms.robot.RobotGateConfig).
name: thriftydagger
