#!/usr/bin/env bash
# The main job on the embedded default: installs dependencies, builds relcam (release) and
# computes the paper's figure 1 (special-relativistic and warp aberration curves) as
# out/figure1.csv and out/figure1.png. Later stages (capture, stitch, render) join this job.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install-deps.sh
cmake --preset release >/dev/null
cmake --build --preset release
./build/release/relcam figure1 --out out
