# The plant bridge on pe_board_emulator over UDP (plant:=emulator): the hardware path, UDP
# and calibration included, with the simulated arm inside the emulator. It activates itself
# at start-up like the simulation; on a real arm use plant:=hardware.
/pe_arm/plant_bridge:
  ros__parameters:
    mode: hardware
    autostart: true
