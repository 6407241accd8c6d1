#!/usr/bin/env bash
# systemd-analyze on relcamd.service: `verify` must print nothing (it exits 0 on parse warnings),
# and the offline security exposure must stay at or under the threshold.
set -euo pipefail
unit=$1 binary=$2 threshold=${3:-20}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
sed "s|/usr/bin/relcamd|$binary|" "$unit" > "$dir/relcamd.service"
out=$(systemd-analyze verify --man=no "$dir/relcamd.service" 2>&1) || { echo "$out"; exit 1; }
if [ -n "$out" ]; then echo "systemd-analyze verify: $out"; exit 1; fi
systemd-analyze security --offline=true --threshold="$threshold" "$dir/relcamd.service" | tail -1
