cmake_minimum_required(VERSION 3.25)
project(relcam VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 23)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(RELCAM_BUILD_TESTS "Build the unit, integration and accuracy tests" ON)
option(RELCAM_BUILD_BENCHMARKS "Build the speed-against-error benchmark" ON)
option(RELCAM_WERROR "Treat compiler warnings as errors" OFF)
option(RELCAM_SANITIZERS "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(RELCAM_FUZZ "Build the libFuzzer targets in tests/fuzz/ (Clang only; the fuzz preset)" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

# Warnings for every relcam target.
add_library(relcam_warnings INTERFACE)
target_compile_options(relcam_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow
                                                 -Wnon-virtual-dtor -Wold-style-cast)
if(RELCAM_WERROR)
  target_compile_options(relcam_warnings INTERFACE -Werror)
endif()

if(RELCAM_SANITIZERS)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# Fuzzing: coverage instrumentation for everything a fuzzer links; libFuzzer itself
# (-fsanitize=fuzzer) only on the fuzz targets (tests/fuzz/).
if(RELCAM_FUZZ)
  if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    add_compile_options(-fsanitize=fuzzer-no-link)
  else()
    message(WARNING "RELCAM_FUZZ needs Clang (libFuzzer): no fuzz targets with "
                    "${CMAKE_CXX_COMPILER_ID}")
  endif()
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Boost 1.74 REQUIRED)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)

add_subdirectory(common)
add_subdirectory(render/physics)
add_subdirectory(render)
add_subdirectory(rig)
add_subdirectory(calib)
add_subdirectory(daemon)

# `cpack -G DEB`: a Debian package of the installed tree (docs/jobs.md, "Install").
set(CPACK_PACKAGE_NAME relcam)
set(CPACK_PACKAGE_CONTACT "relcam developers <relcam@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "relativistic views of real places: capture, stitch, render")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "ffmpeg, systemd")
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_STRIP_FILES ON)  # debug information stays in the build tree
# /etc/relcam/* are conffiles (an upgrade keeps local edits); the maintainer scripts create the
# user, group and directories and reload udev and systemd (config/debian/).
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
    ${PROJECT_SOURCE_DIR}/config/debian/conffiles ${PROJECT_SOURCE_DIR}/config/debian/postinst
    ${PROJECT_SOURCE_DIR}/config/debian/prerm ${PROJECT_SOURCE_DIR}/config/debian/postrm)
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION ON)
include(CPack)

if(RELCAM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(RELCAM_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
