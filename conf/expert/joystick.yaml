# A real person with a joystick, gamepad or steering wheel and pedals as the expert
# (hgd/person/), read through pygame's joystick API.
# Under hgdagger they take over by turning the wheel past the dead band (or with the
# takeover button) and hand back with the hand-back button -- the paper's protocol; under
# bc they drive throughout; under dagger a coin picks whose command is executed each step.
# Find your device's axis and button indices with any joystick tester (e.g. `jstest`).
# Unplugging it mid-session slows the car to a stop and ends the session, keeping every
# completed rollout. (human/driver/gate, the simulated expert's, are not used.)
kind: joystick
input:
  device: 0  # pygame joystick index
  steering_axis: 0
  steering_scale: 1.0  # axis x scale, clipped to [-1, 1] = fraction of steering_range
  invert_steering: true  # devices report right as +1; hgd steers positive to the left
  steering_range: 0.4  # rad at full deflection
  dead_band: 0.05  # fraction of full deflection beyond which turning is a takeover
  throttle_axis: null  # pedal axis raising the speed command (e.g. 1 on a wheel set)
  brake_axis: null  # pedal axis lowering it (e.g. 2)
  pedal_released: 1.0  # pedal axis value at rest
  pedal_pressed: -1.0  # ... and fully pressed
  faster_button: null
  slower_button: null
  takeover_button: null  # null: take over by turning the wheel only
  handback_button: 0
  cruise_speed: 4.5  # m/s at the start of each rollout
  speed_range: [0.0, 8.0]
  speed_rate: 2.0  # m/s per s at full pedal or while a speed button is held
  stop_rate: 2.0  # m/s per s: the command's fall to 0 once the joystick is lost
session:
  realtime: true
  wait_for_start: true
  stop_speed: 0.1
  stop_timeout: 15.0
  doubt_range: [1.0e-06, 1.0]  # the doubt bar's ends (log scale)
  threshold: null  # tau on the doubt bar; null: from the threshold stage's file (root's, else outputs/threshold/seed_<s>.json)
  show_threshold: true  # false: no tau on the doubt bar
