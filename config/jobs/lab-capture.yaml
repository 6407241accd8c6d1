# The lab's whole pipeline on the simulated rig: the fork-arm head shoots a 4 pi panorama (the
# scene camera photographs the bundled forest panorama as its far environment, with a room of
# near objects), the stitcher registers the shots with the rig's calibration, and the render
# falls towards a Schwarzschild black hole in the stitched place (docs/jobs.md "Capture and
# stitch"). Paths are relative to the input roots: for `relcam run`, the job's directory,
# data/ and config/.
version: 1
name: lab-capture
capture:
  rig: rig-sim-scene.yaml
  plan: full          # the whole sphere (the default, render, shoots only what the frames see)
  overlap: 0.3
  scene: panoramas/forest.exr
stitch:
  calibration: calibration/sim-scene.yaml
  width: 2048
render:
  metric: {kind: schwarzschild, r_obs: 12}
  axis: {yaw: 180, pitch: 0}
  camera: {width: 480, height: 270, fov_deg: 100}
  filter: footprint
sequence:
  frames: 12
  keyframes:
    r_obs: [[0, 12], [1, 4]]
outputs: {png: true, exr: false, movie: true}
