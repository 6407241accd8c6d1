relcam_add_test(relcam_spectral_test LABELS unit
  SOURCES spectral_test.cpp LIBS relcam::spectral)

relcam_add_test(relcam_gl_geometry_test LABELS integration
  SOURCES gl_geometry_test.cpp LIBS relcam::render)

relcam_add_test(relcam_view_map_test LABELS unit
  SOURCES view_map_test.cpp LIBS relcam::render)

relcam_add_test(relcam_gl_quality_test LABELS integration
  SOURCES gl_quality_test.cpp LIBS relcam::render)
target_compile_definitions(relcam_gl_quality_test PRIVATE RELCAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
