# pe_hybrid as a ROS 2 package (ament_cmake driving cargo). colcon builds it beside
# pe_hybrid_msgs; it installs
#   lib/pe_hybrid/<every executable of the pe_hybrid_nodes crate>   (ros2 run pe_hybrid ...)
#   share/pe_hybrid/launch/pe_arm.launch.yaml                       (ros2 launch pe_hybrid ...)
#   share/pe_hybrid/params/...                                       ($(find-pkg-share pe_hybrid)/params)
#   share/pe_hybrid/package.xml, the ament index marker, the environment hooks (ament_package)
# The executables are the cargo workspace's release build: cargo itself decides what to
# rebuild, so `colcon build` after a change rebuilds only what changed.
cmake_minimum_required(VERSION 3.16)
project(pe_hybrid C)  # C only for the dependencies' CMake (find_library); no C is compiled

find_package(ament_cmake REQUIRED)
# Declared in package.xml and found here, so that a workspace builds the interfaces first
# and a missing pe_hybrid_msgs fails at configure time, naming it.
find_package(pe_hybrid_msgs REQUIRED)

# The cargo workspace is this directory's parent (the repository's top level).
get_filename_component(PE_HYBRID_WORKSPACE "${CMAKE_CURRENT_SOURCE_DIR}/.." REALPATH)

find_program(CARGO_EXECUTABLE cargo HINTS "$ENV{CARGO_HOME}/bin" "$ENV{HOME}/.cargo/bin")
if(NOT CARGO_EXECUTABLE)
  message(FATAL_ERROR "pe_hybrid: cargo not found (PATH, $CARGO_HOME/bin, ~/.cargo/bin). Install Rust 1.88 or newer with rustup (docs/ros2-package.md).")
endif()
execute_process(COMMAND "${CARGO_EXECUTABLE}" --version OUTPUT_VARIABLE PE_HYBRID_CARGO_VERSION OUTPUT_STRIP_TRAILING_WHITESPACE)
message(STATUS "pe_hybrid: ${PE_HYBRID_CARGO_VERSION} (${CARGO_EXECUTABLE})")

# Where cargo builds. By default inside this package's build directory, so that the source
# tree (often a checkout under the workspace's src/) gets no target/. A checkout that has
# already built the release binaries can point this at its own target/ to reuse them.
set(PE_HYBRID_CARGO_TARGET_DIR "${CMAKE_CURRENT_BINARY_DIR}/cargo_target"
  CACHE PATH "cargo's --target-dir for the pe_hybrid executables")

# Every executable of the crate (nodes/src/bin/*.rs). tests/ros2/check_install.py compares
# this installed list with cargo's own, so an executable added there and not here fails.
set(PE_HYBRID_EXECUTABLES
  planner pam_converter motor_stabilizer plant_bridge recorder
  pe_request pe_plan pe_launch pe_bag pe_watch pe_identify pe_lifecycle pe_board_emulator)

set(_bins)
set(_outputs)
foreach(_exe ${PE_HYBRID_EXECUTABLES})
  list(APPEND _bins --bin ${_exe})
  list(APPEND _outputs "${PE_HYBRID_CARGO_TARGET_DIR}/release/${_exe}")
endforeach()

# Always run: cargo's own fingerprints make an up-to-date build a no-op. patch_crates.sh
# first builds the patched DDS stack the workspace compiles against (third_party/patches),
# and does nothing when it is already in place.
add_custom_target(pe_hybrid_cargo ALL
  COMMAND "${PE_HYBRID_WORKSPACE}/launch_scripts/patch_crates.sh"
  COMMAND "${CMAKE_COMMAND}" -E env "CARGO_TARGET_DIR=${PE_HYBRID_CARGO_TARGET_DIR}"
          "${CARGO_EXECUTABLE}" build --release --locked -p pe_hybrid_nodes ${_bins}
  WORKING_DIRECTORY "${PE_HYBRID_WORKSPACE}"
  COMMENT "cargo build --release -p pe_hybrid_nodes (target dir ${PE_HYBRID_CARGO_TARGET_DIR})"
  USES_TERMINAL
  VERBATIM)

install(PROGRAMS ${_outputs} DESTINATION lib/${PROJECT_NAME})
install(FILES "${PE_HYBRID_WORKSPACE}/launch_scripts/pe_arm.launch.yaml"
  DESTINATION share/${PROJECT_NAME}/launch)
install(DIRECTORY "${PE_HYBRID_WORKSPACE}/params/"
  DESTINATION share/${PROJECT_NAME}/params
  FILES_MATCHING PATTERN "*.yaml")
install(FILES "${PE_HYBRID_WORKSPACE}/docs/model.md" "${PE_HYBRID_WORKSPACE}/README.md"
  DESTINATION share/${PROJECT_NAME}/doc)

ament_export_dependencies(pe_hybrid_msgs)
ament_package()
