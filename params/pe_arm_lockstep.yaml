# Overrides for a lockstep simulation (use after pe_arm.yaml): plant time advances only when
# the step's commands are in, so wall-clock gaps say nothing about the plant; the controllers
# call their inputs stale only after 50 periods (0.2 s) without a joint state.
/pe_arm/plant_bridge:
  ros__parameters:
    lockstep: true
/pe_arm/pam_converter:
  ros__parameters:
    stale_periods: 50
/pe_arm/motor_stabilizer:
  ros__parameters:
    stale_periods: 50
