relcam_add_test(relcam_spectral_test LABELS unit
  SOURCES spectral_test.cpp LIBS relcam::spectral)

relcam_add_test(relcam_gl_geometry_test LABELS integration
  SOURCES gl_geometry_test.cpp LIBS relcam::render)

relcam_add_test(relcam_view_map_test LABELS unit
  SOURCES view_map_test.cpp tables_test.cpp LIBS relcam::render)

relcam_add_test(relcam_gl_quality_test LABELS integration
  SOURCES gl_quality_test.cpp LIBS relcam::render)
target_compile_definitions(relcam_gl_quality_test PRIVATE RELCAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# The GLFW window under Xvfb (runs the relcam binary).
relcam_add_test(relcam_preview_test LABELS integration
  SOURCES preview_test.cpp LIBS relcam::render relcam::common)
target_compile_definitions(relcam_preview_test PRIVATE RELCAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(relcam_preview_test relcam)

relcam_add_test(relcam_movie_test LABELS unit
  SOURCES movie_test.cpp LIBS relcam::render relcam::common)

# The visible-region planner against dense per-pixel evaluation; mask plans (rig).
relcam_add_test(relcam_visibility_test LABELS unit
  SOURCES visibility_test.cpp LIBS relcam::render relcam::rig)

# Validity of the image-based approximation: ray asymptotes against an independent orbit
# integration, the rig's parallax against the scene camera.
relcam_add_test(relcam_validity_test LABELS unit
  SOURCES validity_test.cpp LIBS relcam::render relcam::rig)

# The EGL device backend: the platform rule, and (with Mesa's software EGL device) the same
# frames through EGL and OSMesa.
relcam_add_test(relcam_gl_egl_test LABELS integration
  SOURCES gl_egl_test.cpp LIBS relcam::render)

# Cube-map panorama files: OpenEXR's layout and the horizontal cross, loaded and rendered.
relcam_add_test(relcam_cube_map_test LABELS unit
  SOURCES cube_map_test.cpp LIBS relcam::render)
