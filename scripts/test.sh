#!/usr/bin/env bash
# Builds and runs every test: the dev build (-Werror) with the default test set (unit,
# accuracy, the fast form of the dense sweep), then the same tests under AddressSanitizer and
# UndefinedBehaviorSanitizer, then the benchmark in its fast form (a smoke run; the committed
# bench/REPORT.md, bench/RENDER.md, bench/DAEMON.md, bench/SCALE.md, bench/STITCH.md and
# bench/SCENE.md come from the full runs; the stitch bench's fast form runs relcam alone, Hugin
# being a --bench dependency; the scene bench's fails should a render read an uncaptured texel),
# then a minute of fuzzing the job parser (tests/fuzz/). Slow sweeps:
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
./build/dev/bench/relcam_scene_bench --fast --out build/dev/bench-fast >build/dev/bench-fast/scene.log 2>&1 ||
  { cat build/dev/bench-fast/scene.log; exit 1; }
python3 bench/daemon_bench.py build/dev --fast --out build/dev/bench-fast >/dev/null
python3 bench/scale_bench.py build/dev --fast --out build/dev/bench-fast >/dev/null
python3 bench/stitch_bench.py build/dev --fast --no-hugin --out build/dev/bench-fast >/dev/null
# The job parser under libFuzzer with ASan + UBSan for a minute (tests/fuzz/), on a fresh copy of
# the seeds: config/jobs/*.yaml and the parser tests' hostile corpus. A crash, leak, hang or
# broken contract fails the script and leaves the reproducer in build/fuzz/run/artifacts/.
echo "== fuzz: the job parser (60 s)"
cmake --preset fuzz >/dev/null
cmake --build --preset fuzz -j "$jobs"
run=build/fuzz/run
rm -rf "$run"
mkdir -p "$run/corpus" "$run/seeds" "$run/artifacts"
cp config/jobs/*.yaml "$run/seeds/"
./build/fuzz/tests/fuzz/relcam_job_seeds "$run/seeds" >/dev/null
if ! ASAN_OPTIONS=detect_leaks=1 LSAN_OPTIONS="suppressions=$PWD/tests/lsan.supp" \
     UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
     ./build/fuzz/tests/fuzz/relcam_job_fuzz -dict=tests/fuzz/job.dict -max_len=16384 \
       -max_total_time=60 -timeout=25 -rss_limit_mb=2048 -print_final_stats=1 \
       -artifact_prefix="$run/artifacts/" "$run/corpus" "$run/seeds" >"$run/fuzz.log" 2>&1; then
  tail -n 80 "$run/fuzz.log"
  echo "fuzz: FAILED; reproducer: $(ls "$run"/artifacts/* 2>/dev/null)" \
       "(./build/fuzz/tests/fuzz/relcam_job_fuzz FILE)"
  exit 1
fi
grep -E '^#[0-9]+[[:space:]]+DONE' "$run/fuzz.log"
