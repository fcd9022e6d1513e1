# The pe_hybrid suite on the simulated arm, in the ROS 2 YAML launch format.
# For real time, also pass lockstep_params:=<a file without the lockstep overrides>, e.g.
# the main params file again.
#   with ROS 2:    ros2 launch pe_hybrid pe_arm.launch.yaml lockstep:=true
#   without ROS 2: target/release/pe_launch launch_scripts/pe_arm.launch.yaml lockstep:=true
# record:=true also records every suite topic (bag:=DIR, bag_storage:=mcap|sqlite3).
launch:
- arg:
    name: lockstep
    default: "false"
    description: "true: plant time advances only when the step's commands are in"
- arg:
    name: lockstep_params
    default: "$(find-pkg-share pe_hybrid)/params/pe_arm_lockstep.yaml"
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
    exec: plant_bridge
    name: plant_bridge
    namespace: /pe_arm
    param:
    - {from: "$(find-pkg-share pe_hybrid)/params/pe_arm.yaml"}
    - {from: "$(var lockstep_params)"}
    - {name: lockstep, value: "$(var lockstep)"}
- node:
    pkg: pe_hybrid
    exec: pam_converter
    name: pam_converter
    namespace: /pe_arm
    param:
    - {from: "$(find-pkg-share pe_hybrid)/params/pe_arm.yaml"}
    - {from: "$(var lockstep_params)"}
- node:
    pkg: pe_hybrid
    exec: motor_stabilizer
    name: motor_stabilizer
    namespace: /pe_arm
    param:
    - {from: "$(find-pkg-share pe_hybrid)/params/pe_arm.yaml"}
    - {from: "$(var lockstep_params)"}
- node:
    pkg: pe_hybrid
    exec: planner
    name: planner
    namespace: /pe_arm
    param:
    - {from: "$(find-pkg-share pe_hybrid)/params/pe_arm.yaml"}
    - {from: "$(var lockstep_params)"}
