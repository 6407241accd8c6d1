# calib/: the rig's kinematic calibration with Ceres (docs/calib.md), the stitcher
# (docs/stitch.md) and the relcam-calib tool.
find_package(Ceres REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d video aruco)
find_package(glfw3 3.3 REQUIRED)
find_package(OpenGL REQUIRED)
find_package(OpenImageIO REQUIRED CONFIG)

add_library(relcam_calib
  src/rig_calibration.cpp
  src/synthetic.cpp
  src/intrinsics.cpp
  src/charuco.cpp
  src/live_view.cpp
  src/calibration_file.cpp
  src/cli.cpp
  src/features.cpp
  src/sift_features.cpp
  src/stitch.cpp
  src/stitch_blend.cpp
  src/stitch_io.cpp
)
add_library(relcam::calib ALIAS relcam_calib)
target_include_directories(relcam_calib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(relcam_calib
  PUBLIC relcam::rig relcam::common Eigen3::Eigen
  PRIVATE relcam_warnings fmt::fmt CLI11::CLI11 Ceres::ceres ${OpenCV_LIBS}
          OpenImageIO::OpenImageIO glfw OpenGL::GL)
target_include_directories(relcam_calib SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

add_executable(relcam-calib src/main.cpp)
target_link_libraries(relcam-calib PRIVATE relcam::calib relcam_warnings)
