relcam_add_test(relcam_rig_test LABELS unit
  SOURCES maestro_test.cpp mount_test.cpp capture_plan_test.cpp capture_test.cpp rig_config_test.cpp v4l2_test.cpp
  LIBS relcam::rig)
find_package(OpenCV REQUIRED COMPONENTS core imgcodecs)
target_link_libraries(relcam_rig_test PRIVATE ${OpenCV_LIBS})
target_include_directories(relcam_rig_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

# The strict YAML reader lives in common/ (shared with the daemon's job files).
relcam_add_test(relcam_yaml_test LABELS unit
  SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/../unit/common/yaml_test.cpp
  LIBS relcam::common)
target_compile_definitions(relcam_rig_test PRIVATE RELCAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# The rig's command-line verbs (daemon/src/cli_rig.cpp), driven in-process.
relcam_add_test(relcam_cli_rig_test LABELS unit
  SOURCES cli_rig_test.cpp ${PROJECT_SOURCE_DIR}/daemon/src/cli_rig.cpp
  LIBS relcam::rig relcam::render CLI11::CLI11 fmt::fmt)
target_compile_definitions(relcam_cli_rig_test PRIVATE RELCAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# The physically modelled simulator: lens models (common/lens.h), the head's kinematics, the
# panorama-backed scene camera.
relcam_add_test(relcam_sim_test LABELS unit
  SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/../unit/common/lens_test.cpp kinematics_test.cpp
          sim_scene_test.cpp
  LIBS relcam::rig)
