#pragma once
// GLSL 4.50 core source of the table-driven spectral shift, to be pasted into a shader after its
// #version line. ShiftTable::evaluate (shift_table.cpp) is its CPU twin, operation by operation;
// keep the two in step.
//
//   vec3 relcamShiftRgb(sampler2D table, vec2 ln_ratio_range, vec3 rgb, float ratio,
//                       bool searchlight, bool colour_shift, bool desaturate);
//
// table: the ShiftTable texels as an RGBA32F texture, width = size, height = 7 (read with
// texelFetch only, so filtering and mipmaps do not matter). ln_ratio_range: (lnRatioMin(),
// lnRatioMax()). rgb: linear Rec.709, finite. ratio: freq_ratio nu_obs/nu_src. desaturate:
// GamutMap::kDesaturate (true) or kClamp (false). Returns linear Rec.709, non-negative.

#include <string_view>

namespace relcam::spectral {

inline constexpr std::string_view kShiftGlsl = R"glsl(
// relcam spectral colour shift (docs/colour.md). CPU twin: relcam::spectral::ShiftTable::evaluate.
const vec3 kRelcamLuma = vec3(0.21263901, 0.71516868, 0.07219232);

vec4 relcamShiftRow(sampler2D table, int row, int j0, float f) {
  vec4 a = texelFetch(table, ivec2(j0, row), 0);
  vec4 b = texelFetch(table, ivec2(j0 + 1, row), 0);
  return a * (1.0 - f) + b * f;
}

vec3 relcamShiftRgb(sampler2D table, vec2 ln_ratio_range, vec3 rgb, float ratio,
                    bool searchlight, bool colour_shift, bool desaturate) {
  if (!(ratio > 0.0) || isinf(ratio)) return vec3(0.0);
  rgb = max(rgb, vec3(0.0));
  float ln_ratio = log(ratio);
  float ln_gain = searchlight ? 4.0 * ln_ratio : 0.0;
  if (!colour_shift) return rgb * exp(ln_gain);

  // Position in the table, linear in ln(ratio), clamped to its range.
  int n = textureSize(table, 0).x;
  float t = (clamp(ln_ratio, ln_ratio_range.x, ln_ratio_range.y) - ln_ratio_range.x) /
            (ln_ratio_range.y - ln_ratio_range.x);
  float x = t * float(n - 1);
  int j0 = min(int(x), n - 2);
  float f = x - float(j0);

  // Smits' coefficients: white, one secondary (rows 1-3), one primary (rows 4-6).
  float c_white, c_sec, c_pri;
  int row_sec, row_pri;
  if (rgb.r <= rgb.g && rgb.r <= rgb.b) {
    c_white = rgb.r;
    row_sec = 1;  // cyan
    if (rgb.g <= rgb.b) {
      c_sec = rgb.g - rgb.r;
      row_pri = 6;  // blue
      c_pri = rgb.b - rgb.g;
    } else {
      c_sec = rgb.b - rgb.r;
      row_pri = 5;  // green
      c_pri = rgb.g - rgb.b;
    }
  } else if (rgb.g <= rgb.r && rgb.g <= rgb.b) {
    c_white = rgb.g;
    row_sec = 2;  // magenta
    if (rgb.r <= rgb.b) {
      c_sec = rgb.r - rgb.g;
      row_pri = 6;  // blue
      c_pri = rgb.b - rgb.r;
    } else {
      c_sec = rgb.b - rgb.g;
      row_pri = 4;  // red
      c_pri = rgb.r - rgb.b;
    }
  } else {
    c_white = rgb.b;
    row_sec = 3;  // yellow
    if (rgb.r <= rgb.g) {
      c_sec = rgb.r - rgb.b;
      row_pri = 5;  // green
      c_pri = rgb.g - rgb.r;
    } else {
      c_sec = rgb.g - rgb.b;
      row_pri = 4;  // red
      c_pri = rgb.r - rgb.g;
    }
  }

  vec4 w = relcamShiftRow(table, 0, j0, f);
  vec4 s = relcamShiftRow(table, row_sec, j0, f);
  vec4 p = relcamShiftRow(table, row_pri, j0, f);
  vec3 res = c_white * exp(w.a + ln_gain) * w.rgb + c_sec * exp(s.a + ln_gain) * s.rgb +
             c_pri * exp(p.a + ln_gain) * p.rgb;

  // Into the gamut.
  float m = min(res.r, min(res.g, res.b));
  if (m < 0.0) {
    if (desaturate) {
      float y = dot(res, kRelcamLuma);
      res = y > 0.0 ? vec3(y) + (res - vec3(y)) * (y / (y - m)) : vec3(0.0);
    }
    res = max(res, vec3(0.0));
  }
  return res;
}
)glsl";

}  // namespace relcam::spectral
