add_library(relcam_cli src/cli.cpp src/cli_render.cpp src/cli_figures.cpp src/cli_rig.cpp)
# The bundled panorama the demo renders when none is given.
target_compile_definitions(relcam_cli PRIVATE
  RELCAM_DEFAULT_PANORAMA="${PROJECT_SOURCE_DIR}/data/panoramas/city.exr")
add_library(relcam::cli ALIAS relcam_cli)
target_include_directories(relcam_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(relcam_cli PUBLIC relcam::physics relcam::render relcam::rig relcam::common
                                 PRIVATE CLI11::CLI11 fmt::fmt relcam_warnings)

add_executable(relcam src/relcam_main.cpp)
target_link_libraries(relcam PRIVATE relcam::cli relcam_warnings)
set_target_properties(relcam PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
