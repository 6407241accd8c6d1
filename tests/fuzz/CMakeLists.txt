# libFuzzer targets (Clang with -DRELCAM_FUZZ=ON: the `fuzz` preset, run by scripts/test.sh).
# Everything in such a build carries coverage instrumentation (-fsanitize=fuzzer-no-link, set at
# the top level) and ASan + UBSan (RELCAM_SANITIZERS); the fuzzers themselves link libFuzzer.

# relcam_job_fuzz: the job parser, parseJob (daemon/src/job.cpp). It lives in relcam_daemon,
# which links the whole renderer (OSMesa, EGL, GLFW, movies) and the runner; of the renderer the
# parser reaches only the sources below (the names it parses and the keyframe check), so the
# fuzzer compiles those and links the libraries under them. A source missing here shows as an
# undefined symbol at link time. The capture and stitch stages' fields are checked by the rig
# (its configuration, capture plans) and calib (the calibration file) libraries, linked whole.
find_package(OpenImageIO REQUIRED CONFIG)
add_executable(relcam_job_fuzz
  job_fuzz.cpp
  ${PROJECT_SOURCE_DIR}/daemon/src/job.cpp
  ${PROJECT_SOURCE_DIR}/daemon/src/paths.cpp
  ${PROJECT_SOURCE_DIR}/render/src/camera.cpp       # parseProjection
  ${PROJECT_SOURCE_DIR}/render/src/keyframes.cpp    # applyKeyframes
  ${PROJECT_SOURCE_DIR}/render/src/image.cpp        # parseToneMap
  ${PROJECT_SOURCE_DIR}/render/src/gl_renderer.cpp  # parseFilter (GL only through glad pointers)
  ${PROJECT_SOURCE_DIR}/render/src/shaders.cpp
  ${PROJECT_SOURCE_DIR}/render/src/view_map.cpp)
target_include_directories(relcam_job_fuzz PRIVATE ${PROJECT_SOURCE_DIR}/daemon/include
                           ${PROJECT_SOURCE_DIR}/render/include ${PROJECT_SOURCE_DIR}/render/src)
target_link_libraries(relcam_job_fuzz PRIVATE relcam::calib relcam::rig relcam::physics
                      relcam::spectral relcam::common relcam_glad OpenImageIO::OpenImageIO
                      PkgConfig::XXHASH fmt::fmt nlohmann_json::nlohmann_json relcam_warnings)
target_compile_definitions(relcam_job_fuzz PRIVATE
                           RELCAM_FUZZ_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config")
target_link_options(relcam_job_fuzz PRIVATE -fsanitize=fuzzer)

# relcam_job_seeds OUT_DIR: the parser tests' hostile corpus (tests/daemon/bad_jobs.cpp) as seed
# files, beside config/jobs/*.yaml.
add_executable(relcam_job_seeds job_seeds.cpp ${PROJECT_SOURCE_DIR}/tests/daemon/bad_jobs.cpp)
target_include_directories(relcam_job_seeds PRIVATE ${PROJECT_SOURCE_DIR}/tests/daemon)
target_link_libraries(relcam_job_seeds PRIVATE fmt::fmt relcam_warnings)
