# The plant bridge on the simulated arm (launch argument plant:=sim, the default). Nobody is
# strapped to a simulation: the bridge activates itself at start-up.
/pe_arm/plant_bridge:
  ros__parameters:
    mode: sim
    autostart: true
