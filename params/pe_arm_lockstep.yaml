# Overrides for a lockstep simulation (use after pe_arm.yaml): plant time advances only when
# the step's commands are in (or after lockstep_timeout of wall time), so wall-clock gaps say
# nothing about the plant; the controllers call their inputs stale only after 250 periods
# (1 s) without a joint state.
/pe_arm/plant_bridge:
  ros__parameters:
    lockstep: true
    lockstep_timeout: 1.0
    # Over the board emulator (its --lockstep), a host stall must not count as a dead link.
    safety:
      sensor_timeout: 1.0
/pe_arm/pam_converter:
  ros__parameters:
    stale_periods: 250
/pe_arm/motor_stabilizer:
  ros__parameters:
    stale_periods: 250
# In lockstep the plant runs faster than real time: give a plan 1 s of plant time to reach
# the controllers before it starts.
/pe_arm/planner:
  ros__parameters:
    execute_lead: 1.0
