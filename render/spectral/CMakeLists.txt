# Spectral colour shift: RGB -> Smits spectrum -> Doppler shift -> CIE 1931 -> RGB, and the
# table + GLSL function the GL renderer uses (docs/colour.md).
add_library(relcam_spectral
  src/spectral.cpp
  src/shift_table.cpp
)
add_library(relcam::spectral ALIAS relcam_spectral)
target_include_directories(relcam_spectral PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(relcam_spectral PUBLIC Eigen3::Eigen PRIVATE relcam_warnings)

# The figure of docs/colour.md, and the measured errors and timings (--report).
add_executable(relcam_spectral_figure tools/spectral_figure.cpp)
target_link_libraries(relcam_spectral_figure PRIVATE relcam::spectral relcam::common
                                                     relcam_warnings)

# Optional: compile and run kShiftGlsl through OSMesa (GL 4.5 core, llvmpipe) against the CPU twin.
find_library(RELCAM_SPECTRAL_OSMESA OSMesa)
find_path(RELCAM_SPECTRAL_OSMESA_INCLUDE GL/osmesa.h)
if(RELCAM_SPECTRAL_OSMESA AND RELCAM_SPECTRAL_OSMESA_INCLUDE)
  add_executable(relcam_spectral_glsl_check EXCLUDE_FROM_ALL tools/spectral_glsl_check.cpp)
  target_include_directories(relcam_spectral_glsl_check PRIVATE ${RELCAM_SPECTRAL_OSMESA_INCLUDE})
  target_link_libraries(relcam_spectral_glsl_check PRIVATE relcam::spectral
                                                           ${RELCAM_SPECTRAL_OSMESA} relcam_warnings)
endif()
