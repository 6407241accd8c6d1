#!/usr/bin/env bash
# Builds and runs every test: the dev build (-Werror) with the default test set (unit,
# accuracy, the fast form of the dense sweep), then the same tests under AddressSanitizer and
# UndefinedBehaviorSanitizer, then the benchmark in its fast form (a smoke run; the committed
# bench/REPORT.md, bench/RENDER.md, bench/DAEMON.md and bench/SCALE.md come from the full runs). Slow sweeps:
# ctest --preset accuracy -L slow.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install-deps.sh
jobs=$(nproc)
for preset in dev asan-ubsan; do
  echo "== $preset: configure and build"
  cmake --preset "$preset" >/dev/null
  cmake --build --preset "$preset" -j "$jobs"
  echo "== $preset: test"
  ctest --preset "$preset"
done
echo "== benchmark (fast form)"
./build/dev/bench/relcam_bench --fast --out build/dev/bench-fast
./build/dev/bench/relcam_render_bench --fast --out build/dev/bench-fast
python3 bench/daemon_bench.py build/dev --fast --out build/dev/bench-fast >/dev/null
python3 bench/scale_bench.py build/dev --fast --out build/dev/bench-fast >/dev/null
