# Falling towards a Schwarzschild black hole, looking at it: the observer radius goes from 20 M
# down to 3 M (the photon sphere is at r = 3M, physics.md) while the camera turns 30 degrees.
version: 1
name: black-hole-approach
priority: 10
panorama: panoramas/forest.exr
render:
  metric: {kind: schwarzschild, r_obs: 20}
  axis: {yaw: 180, pitch: 0}        # the hole lies ahead, the axis points from it to us
  camera: {width: 480, height: 270, fov_deg: 90}
  filter: footprint
sequence:
  frames: 24
  keyframes:
    r_obs: [[0, 20], [1, 3]]
    yaw: [[0, 0], [1, 30]]
outputs: {png: true, exr: false}
