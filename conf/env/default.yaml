# The driving world (hgd.world.config.WorldConfig): the paper's two-lane road, 3 m lanes,
# 4 m x 1.5 m cars every 30 +- 5 m; units are metres, seconds and radians.
lane_width: 3.0
road_length: 1000.0
obstacle_length: 4.0
obstacle_width: 1.5
obstacle_spacing: 30.0
obstacle_jitter: 5.0
first_obstacle_x: 40.0
end_clearance: 30.0
ego_length: 4.0
ego_width: 1.5
front_axle: 1.25
rear_axle: 1.4
max_steering: 0.5
max_speed: 10.0
speed_gain: 2.0
max_acceleration: 3.0
max_deceleration: 6.0
ego_start_x: 5.0
initial_speed: 4.5
sensor_range: 50.0
policy_frequency: 10.0
simulation_frequency: 20.0
time_limit: 300.0
terminate_on_collision: false
terminate_on_departure: false
offroad_limit: 5.0
