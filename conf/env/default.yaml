# The driving world: hgd.world.config.WorldConfig's defaults, the paper's two-lane road, 3 m
# lanes, 4 m x 1.5 m cars every 30 +- 5 m (metres, seconds, radians). Set a key here only
# where it differs from them (conf/config.yaml's schema/env holds every key).
