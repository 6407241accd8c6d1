#!/usr/bin/env bash
# The main job on the embedded default: installs dependencies, builds relcam (release), computes
# the paper's figure 1 (special-relativistic and warp aberration curves: out/figure1.csv, .png)
# and renders its figures 4-7 and a warp speed-ramp movie from the bundled panorama
# (out/index.html, out/contact_sheet.png, out/warp_ramp.mp4), then runs the example job
# config/jobs/black-hole-approach.yaml with `relcam run` (docs/jobs.md), and the whole lab
# pipeline, config/jobs/lab-capture.yaml: capture on the simulated rig, stitch, render.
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
# The lab's pipeline end to end on the simulated rig (docs/jobs.md "Capture and stitch"): the
# head shoots 48 shots of the forest with a room of near objects, the stitcher registers them
# with config/calibration/sim-scene.yaml, the render falls towards a black hole in the stitched
# place: out/lab-capture/ (capture/, panorama.exr, stitch-report.json, frames, movie.mp4).
./build/release/relcam run config/jobs/lab-capture.yaml --out out/lab-capture --quiet
