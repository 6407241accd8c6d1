pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)

# The daemon module, in two parts. relcam_daemon_core: path confinement, relcamd.yaml, the spool
# and relcamd's service loop; it links nothing heavy, so relcamd starts in milliseconds.
# relcam_daemon: the job schema and validation, the checkpointed runner and the worker process
# that relcamd starts to run jobs (it links the renderer).
add_library(relcam_daemon_core src/paths.cpp src/config.cpp src/spool.cpp src/service.cpp
                               src/journal.cpp src/relcamd_cli.cpp
                               src/cache.cpp)
add_library(relcam::daemon_core ALIAS relcam_daemon_core)
target_include_directories(relcam_daemon_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(relcam_daemon_core PUBLIC relcam::common nlohmann_json::nlohmann_json
                                         PRIVATE PkgConfig::SYSTEMD CLI11::CLI11 fmt::fmt relcam_warnings)
# service.cpp uses the runner's Progress type from a header that names render types.
target_include_directories(relcam_daemon_core PRIVATE
  $<TARGET_PROPERTY:relcam_render,INTERFACE_INCLUDE_DIRECTORIES>)

add_library(relcam_daemon src/job.cpp src/runner.cpp src/stages.cpp src/worker.cpp src/cluster.cpp)
add_library(relcam::daemon ALIAS relcam_daemon)
target_link_libraries(relcam_daemon PUBLIC relcam::daemon_core relcam::render relcam::common
                                           relcam::rig relcam::calib
                                    PRIVATE PkgConfig::XXHASH fmt::fmt relcam_warnings)

add_library(relcam_cli src/cli.cpp src/cli_render.cpp src/cli_figures.cpp src/cli_rig.cpp
                       src/cli_jobs.cpp)
target_sources(relcam_cli PRIVATE src/cli_plan.cpp)  # relcam plan (docs/planning.md)
target_sources(relcam_cli PRIVATE src/cli_cluster.cpp)  # relcam cluster (docs/cluster.md)
target_sources(relcam_cli PRIVATE src/data_dirs.cpp)  # installed or source-tree data
# The bundled panorama the demo renders when none is given, and the data directory that
# `relcam run` lets jobs read from, in a build tree (installed: PREFIX/share/relcam, data_dirs.h).
target_compile_definitions(relcam_cli PRIVATE
  RELCAM_DEFAULT_PANORAMA="${PROJECT_SOURCE_DIR}/data/panoramas/city.exr"
  RELCAM_DATA_DIR="${PROJECT_SOURCE_DIR}/data"
  RELCAM_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config")
add_library(relcam::cli ALIAS relcam_cli)
target_include_directories(relcam_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(relcam_cli PUBLIC relcam::physics relcam::render relcam::rig relcam::common
                                        relcam::daemon relcam::calib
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

# Installation (docs/jobs.md, "Install"): binaries, the worker, the units (relcamd.service and
# the optional relcamd.path) with this prefix's paths, sysusers.d / tmpfiles.d entries, the udev
# rule, the configuration, data and examples.
include(GNUInstallDirs)
set(RELCAM_WORKER_INSTALLED ${CMAKE_INSTALL_FULL_LIBEXECDIR}/relcam/relcam-worker)
target_compile_definitions(relcam_daemon_core PRIVATE
  RELCAM_WORKER_INSTALLED="${RELCAM_WORKER_INSTALLED}"
  RELCAM_CONFIG_INSTALLED="${CMAKE_INSTALL_FULL_SYSCONFDIR}/relcam/relcamd.yaml")
install(TARGETS relcam relcamd RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(TARGETS relcam-worker RUNTIME DESTINATION ${CMAKE_INSTALL_LIBEXECDIR}/relcam)
# The unit and the configuration name the install prefix's paths, substituted at install time
# so that `cmake --install --prefix P` and CPack's /usr both get their own.
install(CODE "
  set(prefix \"\${CMAKE_INSTALL_PREFIX}\")
  if(prefix STREQUAL \"/usr\")
    set(etc /etc)
  else()
    set(etc \"\${prefix}/etc\")
  endif()
  file(READ \"${PROJECT_SOURCE_DIR}/config/relcamd.service\" unit)
  string(REPLACE \"/usr/bin/relcamd\" \"\${prefix}/${CMAKE_INSTALL_BINDIR}/relcamd\" unit \"\${unit}\")
  string(REPLACE \"/etc/relcam/\" \"\${etc}/relcam/\" unit \"\${unit}\")
  file(WRITE \"\$ENV{DESTDIR}\${prefix}/lib/systemd/system/relcamd.service\" \"\${unit}\")
  # The optional path unit (starts relcamd when a job is queued): the same substitutions (it
  # names only the state directory, /var/lib/relcamd, today).
  file(READ \"${PROJECT_SOURCE_DIR}/config/relcamd.path\" path_unit)
  string(REPLACE \"/usr/bin/relcamd\" \"\${prefix}/${CMAKE_INSTALL_BINDIR}/relcamd\" path_unit \"\${path_unit}\")
  string(REPLACE \"/etc/relcam/\" \"\${etc}/relcam/\" path_unit \"\${path_unit}\")
  file(WRITE \"\$ENV{DESTDIR}\${prefix}/lib/systemd/system/relcamd.path\" \"\${path_unit}\")
  file(READ \"${PROJECT_SOURCE_DIR}/config/relcamd.yaml\" conf)
  string(REPLACE \"/usr/share/relcam\" \"\${prefix}/${CMAKE_INSTALL_DATADIR}/relcam\" conf \"\${conf}\")
  file(WRITE \"\$ENV{DESTDIR}\${etc}/relcam/relcamd.yaml\" \"\${conf}\")
  # The rig configurations beside it (/etc for /usr, as Debian wants; GNUInstallDirs' relative
  # etc would put them in /usr/etc in the .deb).
  foreach(rig rig-sim.yaml rig-maestro-uvc.yaml)
    file(COPY_FILE \"${PROJECT_SOURCE_DIR}/config/\${rig}\" \"\$ENV{DESTDIR}\${etc}/relcam/\${rig}\")
  endforeach()
  message(STATUS \"Installing: \$ENV{DESTDIR}\${prefix}/lib/systemd/system/relcamd.service, relcamd.path, \${etc}/relcam/relcamd.yaml\")
")
install(FILES ${PROJECT_SOURCE_DIR}/config/sysusers.d/relcam.conf DESTINATION lib/sysusers.d)
install(FILES ${PROJECT_SOURCE_DIR}/config/tmpfiles.d/relcam.conf DESTINATION lib/tmpfiles.d)
install(FILES ${PROJECT_SOURCE_DIR}/config/70-relcam.rules DESTINATION lib/udev/rules.d)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/data/panoramas DESTINATION ${CMAKE_INSTALL_DATADIR}/relcam)
# The simulated rigs and the scene rig's calibration, in the input root /usr/share/relcam, so a
# daemon job can capture on the simulator (config/jobs/lab-capture.yaml).
install(FILES ${PROJECT_SOURCE_DIR}/config/rig-sim.yaml ${PROJECT_SOURCE_DIR}/config/rig-sim-scene.yaml
        DESTINATION ${CMAKE_INSTALL_DATADIR}/relcam)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/config/calibration DESTINATION ${CMAKE_INSTALL_DATADIR}/relcam)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/config/jobs DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(FILES ${PROJECT_SOURCE_DIR}/docs/jobs.md ${PROJECT_SOURCE_DIR}/README.md
        DESTINATION ${CMAKE_INSTALL_DOCDIR})
