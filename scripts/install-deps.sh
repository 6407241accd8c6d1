#!/usr/bin/env bash
# Installs every Debian 12 package that relcam's build, tests and demo need.
# Idempotent: when everything is present it only runs dpkg-query and exits.
#
#   scripts/install-deps.sh            the build, tests and demo (what CI installs)
#   scripts/install-deps.sh --bench    also the optional benchmark tools (Hugin's command-line
#                                      tools and enblend for bench/stitch_bench.py); the same
#                                      with RELCAM_BENCH_DEPS=1
set -euo pipefail

bench="${RELCAM_BENCH_DEPS:-0}"
for arg in "$@"; do
  case "$arg" in
    --bench) bench=1 ;;
    *) echo "usage: $0 [--bench]" >&2; exit 2 ;;
  esac
done

PACKAGES=(
  # toolchain
  build-essential cmake ninja-build pkg-config git clang-format clang-tidy
  # fuzzing (tests/fuzz/, the fuzz preset): Clang 19, as Debian's clang (14) lacks what
  # libstdc++ 12's <expected> needs (__cpp_concepts >= 202002L); libFuzzer and the sanitizer
  # runtimes (a Recommends, skipped by --no-install-recommends); llvm-symbolizer for the stacks
  clang-19 libclang-rt-19-dev llvm-19
  # libraries
  libeigen3-dev libboost-dev libspdlog-dev libfmt-dev libcli11-dev nlohmann-json3-dev libxxhash-dev
  # tests and benchmarks
  libgtest-dev libgmock-dev libbenchmark-dev valgrind
  # plots (figure 1, benchmark report)
  gnuplot-nox
  # renderer: images, OpenGL (OSMesa headless, EGL devices headless, GLFW window, glad loader),
  # movies, Xvfb for tests
  libopenimageio-dev openimageio-tools libosmesa6-dev libegl-dev libegl-mesa0 libglfw3-dev
  python3-glad ffmpeg xvfb xauth
  # rig: Maestro over libusb, umockdev kernel-ABI emulation, YAML configs, image codecs
  libusb-1.0-0-dev umockdev libumockdev-dev libyaml-cpp-dev libyaml-dev libopencv-dev libssl-dev
  # calib: rig calibration and bundle adjustment; ChArUco boards (OpenCV's aruco module)
  libceres-dev libopencv-contrib-dev
  # daemon: sd_notify and the journal (libsystemd), unit checks (systemd-analyze)
  libsystemd-dev systemd
  # cluster: a one-node Slurm cluster for the tests and bench/scale_bench.py (slurmctld, slurmd, munge)
  slurm-wlm munge
)
if [ "$bench" = 1 ]; then
  # opt-in: bench/stitch_bench.py's comparison with Hugin (pto_gen, cpfind, cpclean,
  # autooptimiser, pano_modify, nona; enblend)
  PACKAGES+=(hugin-tools enblend)
fi

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} packages present"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
