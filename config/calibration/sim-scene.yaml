# relcam rig calibration (docs/calib.md)
# Made by: relcam capture --rig config/rig-sim-scene.yaml --out CAP && relcam-calib rig CAP --out config/calibration/sim-scene.yaml
format: relcam.rig-calibration
schema_version: 1
image: {width: 640, height: 480}
lens:
  model: brown-conrady
  fx: {value: 553.6238020469775, std: 1.1381724226316172}
  fy: {value: 553.8199002704367, std: 1.1051451767337768}
  cx: {value: 319.77043234968005, std: 0.19837642207548137}
  cy: {value: 239.02925516250164, std: 0.3267385155831358}
  k1: {value: -0.18030634036839202, std: 0.0011618388282496057}
  k2: {value: 0.04012037777012008, std: 0.0019228796926254869}
  k3: {value: 0, fixed: true}
  p1: {value: -5.559449681611554e-05, std: 0.00012663884174732407}
  p2: {value: -0.000563301839010041, std: 7.006624740174071e-05}
kinematics:
  pan_axis_tilt_x_deg: {value: 0, fixed: true}
  pan_axis_tilt_y_deg: {value: 0, fixed: true}
  tilt_axis_offset_mm: {value: 1.3845940766863727, std: 0.28443637799589183}
  tilt_axis_nonorthogonality_deg: {value: 0.1771923348900162, std: 0.0032290081102788054}
  camera_offset_x_mm: {value: 10.690261074148637, std: 1.1446912329488421}
  camera_offset_y_mm: {value: -0.12368647551195594, std: 0.09663861280804795}
  camera_offset_z_mm: {value: 1.1128583060973567, std: 0.33451941942568414}
  camera_mount_yaw_deg: {value: 0.27081983147762545, std: 0.021000882008566056}
  camera_mount_pitch_deg: {value: -0.37647547783025653, std: 0.023945678817828563}
  camera_mount_roll_deg: {value: 0.47066809871250187, std: 0.0023401379597374522}
  pan_offset_deg: {value: 0, fixed: true}
  pan_scale: {value: 1.0017535223638574, std: 2.071670287214029e-05}
  pan_quadratic_per_deg: {value: -5.208125104494952e-07, std: 3.153051217741657e-07}
  tilt_offset_deg: {value: 0, fixed: true}
  tilt_scale: {value: 0.9975788622805128, std: 0.00020496575174266124}
  tilt_quadratic_per_deg: {value: 2.8694001258814637e-05, std: 4.257036118350193e-06}
residuals: {rms_px: 0.46899402963505354, median_px: 0.36175008566534295, max_px: 1.9446218886893076, observations: 7663, outliers: 331, tracks: 2644, shots: 38}
diagnostics:
  - "the optical-centre offset is not determined (standard deviation 1.14 mm, 1604 tracks found nearer than 20 m): the parallax of near features reveals it, so put objects at 0.5-3 m in view of several shots at different pan and tilt angles"
