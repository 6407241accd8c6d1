find_package(OpenSSL REQUIRED)  # libcrypto: SHA-256 of the capture-set images
find_package(OpenCV REQUIRED COMPONENTS core imgcodecs imgproc)
pkg_check_modules(LIBUSB REQUIRED IMPORTED_TARGET libusb-1.0)

add_library(relcam_rig
  src/clock.cpp
  src/maestro_protocol.cpp
  src/maestro.cpp
  src/fake_maestro.cpp
  src/servo_mount.cpp
  src/sim_mount.cpp
  src/capture_plan.cpp
  src/sim_camera.cpp
  src/capture_set.cpp
  src/capture_session.cpp
  src/libusb_transport.cpp
  src/rig_config.cpp
  src/v4l2_io.cpp
  src/fake_v4l2.cpp
  src/v4l2_camera.cpp
  src/kinematics.cpp
  src/sim_scene.cpp
)
add_library(relcam::rig ALIAS relcam_rig)
target_include_directories(relcam_rig PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(relcam_rig
  PUBLIC relcam::common nlohmann_json::nlohmann_json Eigen3::Eigen
  PRIVATE relcam_warnings fmt::fmt PkgConfig::LIBUSB OpenSSL::Crypto ${OpenCV_LIBS})
target_include_directories(relcam_rig SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
