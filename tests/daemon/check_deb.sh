#!/usr/bin/env bash
# `cpack -G DEB` of this build makes a .deb whose files are where docs/jobs.md ("Install") says
# for /usr: the configuration under /etc as conffiles (not /usr/etc), the units naming
# /usr/bin/relcamd and /etc/relcam, stripped binaries, shared-library dependencies found by
# dpkg-shlibdeps, executable maintainer scripts; and the relcam it holds, unpacked anywhere,
# renders an example job from its own share/relcam.
set -euo pipefail
build=$1
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
if ! cpack --config "$build/CPackConfig.cmake" -G DEB -B "$work/pkg" >"$work/cpack.log" 2>&1; then
  cat "$work/cpack.log"
  exit 1
fi
deb=$(ls "$work"/pkg/*.deb)
fail() { echo "$(basename "$deb"): $*"; exit 1; }
dpkg-deb -c "$deb" | awk '{print $6}' | sed 's|^\./|/|' >"$work/files"
for f in /usr/bin/relcam /usr/bin/relcamd /usr/libexec/relcam/relcam-worker \
         /usr/lib/systemd/system/relcamd.service /usr/lib/systemd/system/relcamd.path \
         /usr/lib/sysusers.d/relcam.conf /usr/lib/tmpfiles.d/relcam.conf \
         /usr/lib/udev/rules.d/70-relcam.rules /etc/relcam/relcamd.yaml /etc/relcam/rig-sim.yaml \
         /etc/relcam/rig-maestro-uvc.yaml /usr/share/relcam/panoramas/city.exr \
         /usr/share/relcam/rig-sim-scene.yaml /usr/share/relcam/calibration/sim-scene.yaml \
         /usr/share/doc/relcam/jobs.md /usr/share/doc/relcam/jobs/lab-capture.yaml; do
  grep -qx "$f" "$work/files" || fail "missing $f"
done
if grep -E '^/usr/etc|^/usr/local|_CPack_Packages' "$work/files"; then fail "files outside the FHS places"; fi
depends=$(dpkg-deb -f "$deb" Depends)
for d in ffmpeg systemd libc6 libstdc++6 libsystemd0 libusb-1.0-0; do
  grep -qE "(^|, )${d//+/\\+}( |,|$)" <<<"$depends" || fail "Depends lacks $d: $depends"
done
dpkg-deb -e "$deb" "$work/control"
diff <(sort "$work/control/conffiles") \
     <(printf '%s\n' /etc/relcam/relcamd.yaml /etc/relcam/rig-maestro-uvc.yaml /etc/relcam/rig-sim.yaml) \
  || fail "conffiles"
for s in postinst prerm postrm; do
  [ -x "$work/control/$s" ] || fail "$s not executable"
  sh -n "$work/control/$s" || fail "$s: syntax"
done
dpkg-deb -x "$deb" "$work/root"
root=$work/root
grep -qx "ExecStart=/usr/bin/relcamd --config /etc/relcam/relcamd.yaml" \
  "$root/usr/lib/systemd/system/relcamd.service" || fail "ExecStart does not name /usr and /etc"
grep -q -- "- /usr/share/relcam " "$root/etc/relcam/relcamd.yaml" || fail "input root is not /usr/share/relcam"
for b in usr/bin/relcam usr/bin/relcamd usr/libexec/relcam/relcam-worker; do
  if readelf -S "$root/$b" | grep -q '\.debug_info'; then fail "$b is not stripped"; fi
done
# The unpacked relcam finds its data beside itself: the example job's panorama resolves to the
# package's share/relcam, and the frame is rendered.
"$root/usr/bin/relcam" run "$root/usr/share/doc/relcam/jobs/relativistic-flyby.yaml" \
  --out "$work/out" --cache "$work/cache" --quiet >/dev/null
pano=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["job"]["panorama"])' "$work/out/result.json")
[ "$(realpath "$pano")" = "$(realpath "$root/usr/share/relcam/panoramas/city.exr")" ] \
  || fail "relcam run read $pano, not its own share/relcam"
[ -s "$work/out/frame_00000.png" ] || fail "no frame"
echo "$(basename "$deb"): $(wc -l <"$work/files") entries, Depends: $depends: ok"
