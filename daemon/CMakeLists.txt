pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)

# The daemon module, in two parts. relcam_daemon_core: path confinement, relcamd.yaml, the spool
# and relcamd's service loop; it links nothing heavy, so relcamd starts in milliseconds.
# relcam_daemon: the job schema and validation, the checkpointed runner and the worker process
# that relcamd starts to run jobs (it links the renderer).
add_library(relcam_daemon_core src/paths.cpp src/config.cpp src/spool.cpp src/service.cpp
                               src/relcamd_cli.cpp)
add_library(relcam::daemon_core ALIAS relcam_daemon_core)
target_include_directories(relcam_daemon_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(relcam_daemon_core PUBLIC relcam::common nlohmann_json::nlohmann_json
                                         PRIVATE PkgConfig::SYSTEMD CLI11::CLI11 fmt::fmt relcam_warnings)
# service.cpp uses the runner's Progress type from a header that names render types.
target_include_directories(relcam_daemon_core PRIVATE
  $<TARGET_PROPERTY:relcam_render,INTERFACE_INCLUDE_DIRECTORIES>)

add_library(relcam_daemon src/job.cpp src/runner.cpp src/worker.cpp)
add_library(relcam::daemon ALIAS relcam_daemon)
target_link_libraries(relcam_daemon PUBLIC relcam::daemon_core relcam::render relcam::common
                                    PRIVATE PkgConfig::XXHASH fmt::fmt relcam_warnings)

add_library(relcam_cli src/cli.cpp src/cli_render.cpp src/cli_figures.cpp src/cli_rig.cpp
                       src/cli_jobs.cpp)
target_sources(relcam_cli PRIVATE src/cli_plan.cpp)  # relcam plan (docs/planning.md)
# The bundled panorama the demo renders when none is given, and the data directory that
# `relcam run` lets jobs read from.
target_compile_definitions(relcam_cli PRIVATE
  RELCAM_DEFAULT_PANORAMA="${PROJECT_SOURCE_DIR}/data/panoramas/city.exr"
  RELCAM_DATA_DIR="${PROJECT_SOURCE_DIR}/data")
add_library(relcam::cli ALIAS relcam_cli)
target_include_directories(relcam_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(relcam_cli PUBLIC relcam::physics relcam::render relcam::rig relcam::common
                                        relcam::daemon
                                 PRIVATE CLI11::CLI11 fmt::fmt relcam_warnings)

add_executable(relcam src/relcam_main.cpp)
target_link_libraries(relcam PRIVATE relcam::cli relcam_warnings)
set_target_properties(relcam PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})

add_executable(relcamd src/relcamd_main.cpp)
target_link_libraries(relcamd PRIVATE relcam::daemon_core relcam_warnings)
# Only the libraries relcamd calls (libsystemd, libyaml, fmt): start-up time is a target.
target_link_options(relcamd PRIVATE -Wl,--as-needed)
add_executable(relcam-worker src/relcam_worker_main.cpp)
target_link_libraries(relcam-worker PRIVATE relcam::daemon relcam_warnings)
set_target_properties(relcamd relcam-worker PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
