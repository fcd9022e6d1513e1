# The plant bridge on the real arm's I/O board (plant:=hardware board:=IP:PORT). It starts
# inactive: it reads and publishes, and applies nothing until activated through the ROS 2
# lifecycle interface (`~/change_state` activate; see docs/hardware-path.md). A latched fault (e-stop,
# board fault, lost link, a limit) deactivates it; `~/clear_fault`, then activate, resumes.
/pe_arm/plant_bridge:
  ros__parameters:
    mode: hardware
    autostart: false
    realtime:
      thread_priority: 50   # SCHED_FIFO, as ros2_control; refused without CAP_SYS_NICE (one warning)
      cpu_affinity: -1
      lock_memory: true
