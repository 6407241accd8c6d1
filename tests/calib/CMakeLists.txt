# Rig calibration (calib/): the residual, the solver on synthetic observations, degenerate
# inputs, the calibration file.
find_package(Ceres REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgcodecs)
relcam_add_test(relcam_calib_test LABELS unit
  SOURCES rig_model_test.cpp rig_calibration_test.cpp cli_test.cpp
  LIBS relcam::calib Ceres::ceres fmt::fmt)

relcam_add_test(relcam_calib_accuracy_test LABELS accuracy
  SOURCES rig_calibration_accuracy_test.cpp
  LIBS relcam::calib fmt::fmt)

# Lens intrinsics from rendered chessboard images (calib/intrinsics.h), a few seconds.
relcam_add_test(relcam_calib_intrinsics_test LABELS accuracy
  SOURCES intrinsics_test.cpp
  LIBS relcam::calib fmt::fmt)

# relcam-calib live: the tracker on the simulated scene rig, and the window under Xvfb.
relcam_add_test(relcam_calib_live_test LABELS integration
  SOURCES live_view_test.cpp
  LIBS relcam::calib relcam::common ${OpenCV_LIBS})
target_include_directories(relcam_calib_live_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_compile_definitions(relcam_calib_live_test PRIVATE RELCAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(relcam_calib_live_test relcam-calib)

# From rendered images (about 40 s): "slow", out of the default run. Registered by hand, as
# tests/CMakeLists.txt's sweep.full, so that both labels reach the test.
add_executable(relcam_calib_image_test image_calibration_test.cpp)
target_link_libraries(relcam_calib_image_test PRIVATE relcam::calib fmt::fmt GTest::gtest
                                                      GTest::gtest_main relcam_warnings)
add_test(NAME ImageCalibration.RenderedRoomThroughTheTool COMMAND relcam_calib_image_test)
set_tests_properties(ImageCalibration.RenderedRoomThroughTheTool PROPERTIES
                     LABELS "accuracy;slow" TIMEOUT 600)

# Stitching (calib/stitch.h, docs/stitch.md): simulated 320 x 240 full-sphere captures, a few
# seconds each; the larger captures are in relcam_calib_stitch_slow_test ("slow").
find_package(OpenImageIO REQUIRED CONFIG)
relcam_add_test(relcam_calib_stitch_test LABELS accuracy
  SOURCES stitch_test.cpp
  LIBS relcam::calib fmt::fmt OpenImageIO::OpenImageIO)

# The issue's full-size capture (1280 x 720, 65 deg): "slow", out of the default run.
add_executable(relcam_calib_stitch_slow_test stitch_slow_test.cpp)
target_link_libraries(relcam_calib_stitch_slow_test PRIVATE relcam::calib fmt::fmt GTest::gtest
                                                            GTest::gtest_main relcam_warnings)
add_test(NAME StitchSlow.FullSize1280x720 COMMAND relcam_calib_stitch_slow_test)
set_tests_properties(StitchSlow.FullSize1280x720 PROPERTIES LABELS "accuracy;slow" TIMEOUT 900)
