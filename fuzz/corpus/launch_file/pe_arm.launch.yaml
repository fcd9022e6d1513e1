# The pe_hybrid suite, in the ROS 2 YAML launch format: on the simulated arm (default), on
# the real arm's I/O board (plant:=hardware board:=HOST:PORT), or on the board emulator over
# UDP (plant:=emulator, which also starts pe_board_emulator on board:=...).
# For real time, also pass lockstep_params:=<a file without the lockstep overrides>, e.g.
# the main params file again.
#   with ROS 2:    ros2 launch pe_hybrid pe_arm.launch.yaml lockstep:=true
#   without ROS 2: target/release/pe_launch launch_scripts/pe_arm.launch.yaml lockstep:=true
# record:=true also records every suite topic (bag:=DIR, bag_storage:=mcap|sqlite3).
# model:=FILE gives every node the model in FILE (params/model.yaml's keys, e.g. what
# pe_identify wrote); sim_model:=FILE makes the simulated arm follow another model.
# Over two machines: side:=robot on the arm's computer (bridge, controllers, emulator),
# side:=workstation record:=true on the other (planner, recorder); docs/two-hosts.md.
launch:
- arg:
    name: side
    default: "all"
    choice: [{value: "all"}, {value: "robot"}, {value: "workstation"}]
    description: "all (one machine), robot (plant bridge, controllers, board emulator) or workstation (planner; the recorder with record:=true)"
- arg:
    name: robot_side
    default: "$(not-equals $(var side) workstation)"
    description: "derived from side: whether this machine runs the robot's nodes"
- arg:
    name: plant
    default: "sim"
    description: "sim (the simulated arm), hardware (the I/O board at board:=), or emulator (starts pe_board_emulator)"
- arg:
    name: board
    default: "127.0.0.1:7300"
    description: "the I/O board's IP:PORT (plant:=hardware or emulator)"
- arg:
    name: emulator_args
    default: ""
    description: "extra pe_board_emulator flags (plant:=emulator), e.g. --loss 0.05"
- arg:
    name: lockstep
    default: "false"
    description: "true: plant time advances only when the step's commands are in"
- arg:
    name: lockstep_params
    default: "$(find-pkg-share pe_hybrid)/params/pe_arm_lockstep.yaml"
- arg:
    name: model
    default: ""
    description: "a model file in params/model.yaml's keys for every node (pe_identify's output); empty: the built-in model (= params/model.yaml)"
- arg:
    name: sim_model
    default: ""
    description: "plant:=sim: the simulated arm's own model file (an arm that is not the model, e.g. params/arms/mismatched.yaml)"
- arg:
    name: record
    default: "false"
    description: "true: also start the recorder (every suite topic into a rosbag2 bag)"
- arg:
    name: bag
    default: ""
    description: "the bag directory; empty: rosbag2_<date>-<time> in the working directory"
- arg:
    name: bag_storage
    default: "mcap"
    description: "mcap or sqlite3"
# First, so that it is subscribed before the others publish.
- node:
    pkg: pe_hybrid
    exec: recorder
    name: recorder
    namespace: /pe_arm
    if: "$(var record)"
    param:
    - {name: output, value: "$(var bag)"}
    - {name: storage, value: "$(var bag_storage)"}
- node:
    pkg: pe_hybrid
    exec: pe_board_emulator
    name: board_emulator
    namespace: /pe_arm
    if: "$(equals $(var plant)-$(var robot_side) emulator-true)"
    args: "--bind $(var board) --hardware $(find-pkg-share pe_hybrid)/params/hardware.yaml --lockstep=$(var lockstep) $(var emulator_args)"
- node:
    pkg: pe_hybrid
    exec: plant_bridge
    name: plant_bridge
    namespace: /pe_arm
    if: "$(var robot_side)"
    param:
    - {from: "$(find-pkg-share pe_hybrid)/params/pe_arm.yaml"}
    - {from: "$(var lockstep_params)"}
    - {from: "$(find-pkg-share pe_hybrid)/params/hardware.yaml"}
    - {from: "$(find-pkg-share pe_hybrid)/params/plant_$(var plant).yaml"}
    - {name: lockstep, value: "$(var lockstep)"}
    - {name: board.address, value: "$(var board)"}
    - {name: model_file, value: "$(var model)"}
    - {name: sim_model_file, value: "$(var sim_model)"}
- node:
    pkg: pe_hybrid
    exec: pam_converter
    name: pam_converter
    namespace: /pe_arm
    if: "$(var robot_side)"
    param:
    - {from: "$(find-pkg-share pe_hybrid)/params/pe_arm.yaml"}
    - {from: "$(var lockstep_params)"}
    - {name: model_file, value: "$(var model)"}
- node:
    pkg: pe_hybrid
    exec: motor_stabilizer
    name: motor_stabilizer
    namespace: /pe_arm
    if: "$(var robot_side)"
    param:
    - {from: "$(find-pkg-share pe_hybrid)/params/pe_arm.yaml"}
    - {from: "$(var lockstep_params)"}
    - {name: model_file, value: "$(var model)"}
- node:
    pkg: pe_hybrid
    exec: planner
    name: planner
    namespace: /pe_arm
    if: "$(not-equals $(var side) robot)"
    param:
    - {from: "$(find-pkg-share pe_hybrid)/params/pe_arm.yaml"}
    - {from: "$(var lockstep_params)"}
    - {name: model_file, value: "$(var model)"}
