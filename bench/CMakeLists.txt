add_executable(relcam_bench relcam_bench.cpp)
target_link_libraries(relcam_bench PRIVATE relcam::physics relcam::common fmt::fmt relcam_warnings)
