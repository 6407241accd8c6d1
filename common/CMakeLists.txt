add_library(relcam_common
  src/error.cpp
  src/atomic_file.cpp
  src/plot.cpp
)
add_library(relcam::common ALIAS relcam_common)
target_include_directories(relcam_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(relcam_common PUBLIC fmt::fmt PRIVATE relcam_warnings)
