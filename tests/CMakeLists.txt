find_package(GTest REQUIRED)
include(GoogleTest)

# relcam_add_test(NAME LABELS <labels...> SOURCES <files...> [ENV <VAR=VALUE...>])
function(relcam_add_test name)
  cmake_parse_arguments(T "" "" "LABELS;SOURCES;LIBS;ENV" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main GTest::gmock
                                        relcam_warnings)
  target_compile_definitions(${name} PRIVATE RELCAM_BINARY_DIR="${PROJECT_BINARY_DIR}")
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_FUNCTION_LIST_DIR})  # support/
  gtest_discover_tests(${name} PROPERTIES LABELS "${T_LABELS}" ENVIRONMENT "${T_ENV}"
                       DISCOVERY_TIMEOUT 60)
endfunction()

relcam_add_test(relcam_common_test LABELS unit
  SOURCES unit/common/atomic_file_test.cpp unit/common/sphere_mask_test.cpp LIBS relcam::common)

relcam_add_test(relcam_physics_test LABELS unit
  SOURCES unit/physics/integrator_test.cpp unit/physics/metric_test.cpp
          unit/physics/lut_test.cpp
  LIBS relcam::physics)

relcam_add_test(relcam_cli_test LABELS unit
  SOURCES unit/cli/cli_test.cpp LIBS relcam::cli relcam::physics)

relcam_add_test(relcam_accuracy_test LABELS accuracy
  SOURCES accuracy/closed_form_test.cpp accuracy/hard_cases_test.cpp
  LIBS relcam::physics)

# The dense sweep: a fast form in the default run, the full 10^5 rays per case under "slow".
add_executable(relcam_sweep_test accuracy/sweep_test.cpp)
target_link_libraries(relcam_sweep_test PRIVATE relcam::physics GTest::gtest GTest::gtest_main
                                                relcam_warnings)
add_test(NAME sweep.fast COMMAND relcam_sweep_test)
set_tests_properties(sweep.fast PROPERTIES LABELS "accuracy" ENVIRONMENT "RELCAM_SWEEP_RAYS=2000")
add_test(NAME sweep.full COMMAND relcam_sweep_test)
set_tests_properties(sweep.full PROPERTIES LABELS "accuracy;slow" ENVIRONMENT
                     "RELCAM_SWEEP_RAYS=100000" TIMEOUT 3600)

add_subdirectory(render)
add_subdirectory(rig)
add_subdirectory(daemon)
add_subdirectory(calib)

# libFuzzer targets: only with Clang and -DRELCAM_FUZZ=ON (the fuzz preset; scripts/test.sh).
if(RELCAM_FUZZ AND CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  add_subdirectory(fuzz)
endif()
