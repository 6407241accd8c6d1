# On the spin axis of an extreme Kerr hole (a = 0.998) at r = 6M, looking down at it, on the
# procedural latitude-longitude grid: winding rays and the twist delta_phi are easy to see.
version: 1
name: kerr-grid
panorama: grid:2048
render:
  metric: {kind: kerr, a: 0.998, r_obs: 6}
  axis: {yaw: 180, pitch: 0}
  camera: {projection: fisheye, width: 512, height: 512, fov_deg: 180}
  filter: ss2
outputs: {png: true}
