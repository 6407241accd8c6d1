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

# relcam's rig-aware stitcher against Hugin on the same simulated captures (bench/STITCH.md,
# driven by bench/stitch_bench.py). The captures are the stitching tests' fixtures.
find_package(OpenImageIO REQUIRED CONFIG)
add_executable(relcam_stitch_bench stitch_bench.cpp)
target_link_libraries(relcam_stitch_bench PRIVATE relcam::calib relcam::rig relcam::common
                                                  OpenImageIO::OpenImageIO fmt::fmt
                                                  nlohmann_json::nlohmann_json relcam_warnings)
target_include_directories(relcam_stitch_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests/calib)

# What modelling only what a scene needs saves, and what it costs (bench/SCENE.md, issue 7).
add_executable(relcam_scene_bench scene_bench.cpp)
target_link_libraries(relcam_scene_bench PRIVATE relcam::render relcam::rig relcam::common
                                                 fmt::fmt relcam_warnings)
target_compile_definitions(relcam_scene_bench PRIVATE RELCAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
