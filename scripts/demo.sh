#!/usr/bin/env bash
# The main job on the embedded default: installs dependencies, builds relcam (release), computes
# the paper's figure 1 (special-relativistic and warp aberration curves: out/figure1.csv, .png)
# and renders its figures 4-7 and a warp speed-ramp movie from the bundled panorama
# (out/index.html, out/contact_sheet.png, out/warp_ramp.mp4), then runs the example job
# config/jobs/black-hole-approach.yaml with `relcam run` (docs/jobs.md). Later stages (capture,
# stitch) join this job.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install-deps.sh
cmake --preset release >/dev/null
cmake --build --preset release
./build/release/relcam figure1 --out out
./build/release/relcam figures --out out
# A job file through the same pipeline the daemon runs (checkpointed: run it again and it
# resumes or skips): falling towards a black hole, out/black-hole-approach/ (frames, result.json).
./build/release/relcam run config/jobs/black-hole-approach.yaml --out out/black-hole-approach --quiet
