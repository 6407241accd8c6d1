# The daemon: job files, paths, the spool, the checkpointed runner (in-process) and relcamd
# itself as a process (sd_notify, end to end, crash safety, hostile input).
relcam_add_test(relcam_daemon_test LABELS unit
  SOURCES job_test.cpp job_fuzz_test.cpp spool_test.cpp runner_test.cpp bad_jobs.cpp cache_test.cpp
  LIBS relcam::daemon fmt::fmt)
target_compile_definitions(relcam_daemon_test PRIVATE RELCAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

relcam_add_test(relcamd_test LABELS daemon
  SOURCES relcamd_test.cpp bad_jobs.cpp
  LIBS relcam::cli fmt::fmt nlohmann_json::nlohmann_json)
target_compile_definitions(relcamd_test PRIVATE RELCAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(relcamd_test relcamd relcam-worker relcam)

# Every config/jobs/*.yaml through relcamd (the README's main job among them). Label "examples":
# in the dev run, not the sanitizer run (CMakePresets.json), where relcamd_test's smaller jobs
# cover the same stages.
relcam_add_test(relcam_examples_test LABELS examples
  SOURCES examples_test.cpp LIBS relcam::cli fmt::fmt nlohmann_json::nlohmann_json)
target_compile_definitions(relcam_examples_test PRIVATE RELCAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(relcam_examples_test relcamd relcam-worker)

# relcam cluster: the Slurm seam with a fake, the stages in process, and a one-node Slurm
# cluster (scripts/slurm-local.sh; skipped with the reason where not root or not installed).
relcam_add_test(relcam_cluster_test LABELS daemon
  SOURCES cluster_test.cpp LIBS relcam::daemon fmt::fmt nlohmann_json::nlohmann_json)
target_compile_definitions(relcam_cluster_test PRIVATE RELCAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(relcam_cluster_test relcam)

# The unit file: systemd-analyze verify (any message on stderr fails) and the offline security
# score, on a copy whose ExecStart= names this build's relcamd.
add_test(NAME relcamd.unit
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_unit.sh ${PROJECT_SOURCE_DIR}/config/relcamd.service
                 ${PROJECT_BINARY_DIR}/relcamd)
set_tests_properties(relcamd.unit PROPERTIES LABELS "daemon")

add_test(NAME relcam.install COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_install.sh ${PROJECT_BINARY_DIR})
set_tests_properties(relcam.install PROPERTIES LABELS "daemon")

# The .deb (cpack -G DEB): its files, conffiles, dependencies and scripts, and the relcam in it
# rendering from its own data. Label "package": the dev run (packaging the sanitizer build
# checks nothing more).
add_test(NAME relcam.deb COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_deb.sh ${PROJECT_BINARY_DIR})
set_tests_properties(relcam.deb PROPERTIES LABELS "package" TIMEOUT 600)

# relcamd's logging: the JOURNAL_STREAM match, the journal fields and the stderr form
# (daemon/include/relcam/daemon/journal.h); the read-back from journald skips without one.
pkg_check_modules(RELCAM_TEST_SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)
relcam_add_test(relcam_journal_test LABELS unit
  SOURCES journal_test.cpp LIBS relcam::daemon_core PkgConfig::RELCAM_TEST_SYSTEMD)

# The optional path unit (config/relcamd.path) beside the service: systemd-analyze verify of
# both (any message fails) and its Unit= naming the service.
add_test(NAME relcamd.path
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_unit.sh ${PROJECT_SOURCE_DIR}/config/relcamd.service
                 ${PROJECT_BINARY_DIR}/relcamd 20 ${PROJECT_SOURCE_DIR}/config/relcamd.path)
set_tests_properties(relcamd.path PROPERTIES LABELS "daemon")
