add_library(relcam_common
  src/error.cpp
  src/atomic_file.cpp
  src/plot.cpp
  src/yaml.cpp
  src/process.cpp
  src/sphere_mask.cpp
)
add_library(relcam::common ALIAS relcam_common)
target_include_directories(relcam_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(relcam_common PUBLIC fmt::fmt Eigen3::Eigen PRIVATE relcam_warnings)
# sphere_mask.h serialises to JSON.
target_link_libraries(relcam_common PUBLIC nlohmann_json::nlohmann_json)
# Strict YAML reader (yaml.h) on libyaml's event API.
pkg_check_modules(LIBYAML REQUIRED IMPORTED_TARGET yaml-0.1)
target_link_libraries(relcam_common PRIVATE PkgConfig::LIBYAML)
