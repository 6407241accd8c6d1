# Flat space, the observer moving at 0.9c (special relativity: the closed form, no table) with
# the colour shift and searchlight effect; one equirectangular frame as linear EXR and PNG.
version: 1
name: relativistic-flyby
panorama: panoramas/city.exr
render:
  metric: {kind: minkowski, beta: 0.9}
  camera: {projection: equirect, width: 1024, height: 512}
  doppler: true
outputs: {png: true, exr: true, exposure: -1, tone_map: aces}
