add_executable(relcam_bench relcam_bench.cpp)
target_link_libraries(relcam_bench PRIVATE relcam::physics relcam::common fmt::fmt relcam_warnings)

find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc)
add_executable(relcam_render_bench render_bench.cpp)
target_link_libraries(relcam_render_bench PRIVATE relcam::render relcam::common opencv_core
                                                  opencv_imgproc fmt::fmt relcam_warnings)
target_include_directories(relcam_render_bench SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_compile_definitions(relcam_render_bench PRIVATE RELCAM_BINARY_DIR="${PROJECT_BINARY_DIR}"
                                                       RELCAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(relcam_render_bench relcam)
