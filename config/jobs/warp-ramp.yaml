# The paper's warp drive (figures 1 and 7): the bubble accelerates from 0.8c to 5c while the
# observer looks ahead. 48 frames, 640x360, PNG frames and an H.264 movie.
version: 1
name: warp-ramp
panorama: panoramas/city.exr      # relative to an input root (relcam run: also data/)
render:
  metric: {kind: alcubierre, v: 0.8, sigma: 8, radius: 1}
  camera: {projection: pinhole, width: 640, height: 360, fov_deg: 100}
  filter: bilinear
  budget_px: 0.05
sequence:
  frames: 48
  fps: 24
  keyframes:
    v: [[0, 0.8], [1, 5]]
outputs: {png: true, movie: true}
