add_library(relcam_physics
  src/spacetime.cpp
  src/metric_params.cpp
  src/minkowski.cpp
  src/schwarzschild.cpp
  src/kerr.cpp
  src/kerr_mino.cpp
  src/kerr_quadrature.cpp
  src/alcubierre.cpp
  src/alcubierre_plane.cpp
  src/tracer.cpp
  src/aberration.cpp
  src/lut.cpp
)
add_library(relcam::physics ALIAS relcam_physics)
target_include_directories(relcam_physics PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(relcam_physics PUBLIC relcam::common Boost::headers fmt::fmt
                                     PRIVATE relcam_warnings PkgConfig::XXHASH nlohmann_json::nlohmann_json)
