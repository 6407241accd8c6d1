# A path of panoramas: the simulated rig's dolly carries the fork-arm head down the lab's rail,
# and at each of two stops the head shoots what the frames will see (plan: render); each stop
# is stitched into its own panorama (at the width the frames need: stitch.width defaults to
# render, docs/jobs.md "Panorama width"), and the observer, moving at 0.5c along the rail (the
# metric's axis, yaw 0), sees at every frame the panorama of the stop nearest its place on the
# path (docs/jobs.md "Dolly stops"). The room's near objects shift between the stops; the far
# forest does not.
version: 1
name: lab-dolly
capture:
  rig: rig-sim-scene.yaml
  overlap: 0.3
  scene: panoramas/forest.exr
  stops_mm: [-300, 300]   # on the rail, within its soft limits (mount.axes.dolly)
stitch:
  calibration: calibration/sim-scene.yaml
render:
  metric: {kind: minkowski, beta: 0.5}
  camera: {width: 320, height: 180, fov_deg: 60}
  filter: footprint
sequence:
  frames: 8
  keyframes:
    dolly_mm: [[0, -300], [1, 300]]   # the default path: the first stop to the last
outputs: {png: true, exr: false, movie: true}
