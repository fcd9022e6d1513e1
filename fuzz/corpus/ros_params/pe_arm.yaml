# ROS 2 parameters of the pe_hybrid suite (pass with --params-file). Every key is optional:
# the defaults are the ones shown. The model itself (docs/model.md §2) is under `model:`
# in each node; /** gives them all the same one.
/**:
  ros__parameters:
    use_sim_time: true
/pe_arm/planner:
  ros__parameters:
    swing_preset: paper-deg
    swing_up_preset: paper-swing-up
    max_duration: 30.0      # [s]
    execute_lead: 0.2       # execution starts this long after the latest joint state [s]
    state_timeout: 1.0      # [s]
    busy_goal: reject       # a goal while another executes: reject | preempt (the running one ends "preempted")
    feedback_rate: 10.0     # [Hz] ~/execute_task feedback
    phases:                 # an executed swing's lead-in and controlled end (docs/model.md §12)
      lead_in_motor_limit: 30.0  # [N m] |tau_m| in the lead-in and the end (the excite task's too)
      lead_in_speed: 0.5    # [rad/s] the move to the swing's offset (at least 1 s)
      fade_time: 1.0        # [s] the sinusoid fades in and out over whole periods this long
      end_mode: rest        # rest: lowered to the hanging arm | hold: held at the offset
      hold_time: 1.0        # [s] at rest at the offset before the move down
      rest_speed: 0.3       # [rad/s] the move down (at least 1 s)
      stop_decel: 8.0       # [rad/s^2] a cancel or stop that must brake decelerates at most this (docs/model.md §13)
      settle_time: 1.0      # [s] at rest, hanging, before the plan ends
/pe_arm/pam_converter:
  ros__parameters:
    period: 0.004           # [s]
    stale_periods: 3
    pi:
      kp: 0.001             # [MPa per N m]
      ki: 0.004             # [MPa per N m s]
      integral_limit: 0.05  # [MPa]
/pe_arm/motor_stabilizer:
  ros__parameters:
    period: 0.004
    stale_periods: 3
    motor:
      motor_limit: 300.0    # [N m]
      lqr_enabled: true
      lqr_capture_angle: 0.3 # [rad]
      lqr:
        q_angle: 100.0
        q_velocity: 10.0
        r_motor: 1.0
/pe_arm/plant_bridge:
  ros__parameters:
    mode: sim               # sim | hardware (the I/O board over UDP: params/plant_hardware.yaml)
    autostart: true         # the simulated arm activates at start-up; a real one waits (lifecycle)
    rate: 250.0             # [Hz] = 1 / model.dt
    lockstep: false
    lockstep_timeout: 0.2   # [s]
    command_timeout_periods: 3
    publish_clock: true
    safe_together: true
    joint_name: knee
    robot_description: true # the arm's URDF on /robot_description (from the model and the safety limits)
    tf_rate: 50.0           # [Hz] the knee's transform on /tf (0: none, e.g. with robot_state_publisher)
    safety:                 # enforced whatever the controllers send (docs/node-suite.md: Safety)
      angle_min: -1.0       # [rad] the joint's range of motion (the swing-up swings to -0.72);
      angle_max: 3.441592653589793  # [rad] pi + 0.3. A knee stops at about -0.1
      brake_torque: 30.0    # [N m] braking before an end of the range; beyond it PAM vented, motor only pushes back
      range_fault_margin: 0.1  # [rad] past the range by this: latched fault, the motor damping the motion
      velocity_limit: 20.0  # [rad/s] over it: latched fault (a swing from hanging peaks at 14)
      pressure_max: 0.6     # [MPa]
      motor_torque_limit: 300.0   # [N m]
      pressure_rate_limit: 0.0    # [MPa/s] (0: none; the regulator lags anyway)
      motor_rate_limit: 40000.0   # [N m/s] (0: none)
      sensor_timeout: 0.05  # [s] no valid sensor data: latched fault
    sim:
      substeps: 4
      motor_limit: 300.0
      initial_angle: 0.0
      initial_velocity: 0.0
      initial_pressure: 0.0
      noise:
        angle_std: 0.0
        velocity_std: 0.0
        pressure_std: 0.0
        force_std: 0.0
        seed: 1
      pulse:                # a push on the joint from outside, on the plant clock (tests)
        start: 0.0          # [s]
        duration: 0.0       # [s]; 0 = none
        torque: 0.0         # [N m]
    sim_model_file: ""      # mode sim: the simulated arm's own model (params/model.yaml keys),
                            # an arm that is not the suite's model; "" = the arm is the model
