#!/usr/bin/env bash
# The main job on the embedded default: installs dependencies, builds relcam (release), computes
# the paper's figure 1 (special-relativistic and warp aberration curves: out/figure1.csv, .png)
# and renders its figures 4-7 and a warp speed-ramp movie from the bundled panorama
# (out/index.html, out/contact_sheet.png, out/warp_ramp.mp4). Later stages (capture, stitch)
# join this job.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install-deps.sh
cmake --preset release >/dev/null
cmake --build --preset release
./build/release/relcam figure1 --out out
./build/release/relcam figures --out out
