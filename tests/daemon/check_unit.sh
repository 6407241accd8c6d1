#!/usr/bin/env bash
# systemd-analyze on relcamd.service: `verify` must print nothing (it exits 0 on parse warnings),
# and the offline security exposure must stay at or under the threshold. With a path unit
# (relcamd.path) as the fourth argument, that unit is verified too, beside the service copy, and
# its Unit= must name the service (verify does not check that a triggered unit exists).
#
#   check_unit.sh relcamd.service RELCAMD_BINARY [THRESHOLD [relcamd.path]]
set -euo pipefail
unit=$1 binary=$2 threshold=${3:-20} path_unit=${4:-}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
sed "s|/usr/bin/relcamd|$binary|" "$unit" > "$dir/relcamd.service"
out=$(systemd-analyze verify --man=no "$dir/relcamd.service" 2>&1) || { echo "$out"; exit 1; }
if [ -n "$out" ]; then echo "systemd-analyze verify: $out"; exit 1; fi
if [ -n "$path_unit" ]; then
  cp "$path_unit" "$dir/relcamd.path"
  out=$(systemd-analyze verify --man=no "$dir/relcamd.path" 2>&1) || { echo "$out"; exit 1; }
  if [ -n "$out" ]; then echo "systemd-analyze verify $path_unit: $out"; exit 1; fi
  triggered=$(sed -n 's/^Unit=//p' "$path_unit")
  [ "$triggered" = relcamd.service ] ||
    { echo "$path_unit: Unit=$triggered, not relcamd.service"; exit 1; }
  grep -Eq '^(PathExistsGlob|DirectoryNotEmpty)=/var/lib/relcamd/spool/new(/|$)' "$path_unit" ||
    { echo "$path_unit: does not watch /var/lib/relcamd/spool/new"; exit 1; }
  echo "$path_unit: verified"
fi
systemd-analyze security --offline=true --threshold="$threshold" "$dir/relcamd.service" | tail -1
