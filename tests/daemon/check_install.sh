#!/usr/bin/env bash
# `cmake --install` into a temporary prefix puts every file where docs/jobs.md says, and the
# installed units pass systemd-analyze verify: relcamd.service, naming the installed relcamd,
# and the optional relcamd.path that starts it.
set -euo pipefail
build=$1
prefix=$(mktemp -d)
trap 'rm -rf "$prefix"' EXIT
cmake --install "$build" --prefix "$prefix" >/dev/null
for f in bin/relcam bin/relcamd libexec/relcam/relcam-worker lib/systemd/system/relcamd.service \
         lib/systemd/system/relcamd.path lib/sysusers.d/relcam.conf lib/tmpfiles.d/relcam.conf \
         lib/udev/rules.d/70-relcam.rules \
         etc/relcam/relcamd.yaml etc/relcam/rig-sim.yaml etc/relcam/rig-maestro-uvc.yaml \
         share/relcam/panoramas/city.exr share/doc/relcam/jobs.md \
         share/doc/relcam/jobs/warp-ramp.yaml; do
  [ -e "$prefix/$f" ] || { echo "missing after install: $f"; exit 1; }
done
grep -q "ExecStart=$prefix/bin/relcamd --config $prefix/etc/relcam/relcamd.yaml" \
  "$prefix/lib/systemd/system/relcamd.service" || { echo "ExecStart does not name the prefix"; exit 1; }
grep -q -- "- $prefix/share/relcam " "$prefix/etc/relcam/relcamd.yaml" || { echo "input root not the prefix's"; exit 1; }
out=$(systemd-analyze verify --man=no "$prefix/lib/systemd/system/relcamd.service" 2>&1) || { echo "$out"; exit 1; }
[ -z "$out" ] || { echo "systemd-analyze verify: $out"; exit 1; }
# The optional path unit, beside the service it starts.
out=$(systemd-analyze verify --man=no "$prefix/lib/systemd/system/relcamd.path" 2>&1) || { echo "$out"; exit 1; }
[ -z "$out" ] || { echo "systemd-analyze verify relcamd.path: $out"; exit 1; }
grep -qx "Unit=relcamd.service" "$prefix/lib/systemd/system/relcamd.path" || { echo "relcamd.path: Unit= is not relcamd.service"; exit 1; }
# The installed relcamd reads the installed configuration.
# (/srv/relcam, the second root, comes from tmpfiles.d at a real install: exit 1 here is fine.)
check=$("$prefix/bin/relcamd" --config "$prefix/etc/relcam/relcamd.yaml" --check-config 2>&1 || true)
grep -q "input_root: $prefix/share/relcam" <<<"$check" || { echo "$check"; exit 1; }
# The installed relcam reads its data from the prefix, not from the source tree it was built in.
"$prefix/bin/relcam" run "$prefix/share/doc/relcam/jobs/relativistic-flyby.yaml" \
  --out "$prefix/out" --cache "$prefix/cache" --quiet >/dev/null
pano=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["job"]["panorama"])' "$prefix/out/result.json")
[ "$(realpath "$pano")" = "$(realpath "$prefix/share/relcam/panoramas/city.exr")" ] \
  || { echo "installed relcam run read $pano, not $prefix/share/relcam"; exit 1; }
echo "installed into $prefix: ok"
