#include <algorithm>
#include <cmath>
#include <string>

#include "relcam/spectral/spectral.h"

namespace relcam::spectral {

namespace {

constexpr int kMaxTableSize = 16384;  // GL_MAX_TEXTURE_SIZE is at least this in GL 4.5

float mixf(float a, float b, float f) { return a * (1.0f - f) + b * f; }

}  // namespace

std::expected<ShiftTable, std::string> ShiftTable::build(const TableOptions& options) {
  if (!(options.ratio_min > 0.0) || !std::isfinite(options.ratio_max) ||
      !(options.ratio_max > options.ratio_min))
    return std::unexpected("ShiftTable: need 0 < ratio_min < ratio_max < inf, got [" +
                           std::to_string(options.ratio_min) + ", " +
                           std::to_string(options.ratio_max) + "]");
  if (options.size < 2 || options.size > kMaxTableSize)
    return std::unexpected("ShiftTable: size must be in [2, " + std::to_string(kMaxTableSize) +
                           "], got " + std::to_string(options.size));
  ShiftTable t;
  t.options_ = options;
  t.ln_min_ = static_cast<float>(std::log(options.ratio_min));
  t.ln_max_ = static_cast<float>(std::log(options.ratio_max));
  const int n = options.size;
  t.texels_.assign(static_cast<std::size_t>(4) * n * kBasisCount, 0.0f);
  std::vector<Eigen::Matrix<double, 3, kBasisCount>> v(n);
  for (int j = 0; j < n; ++j) v[j] = shiftedBasisRgb(t.ratioAt(j), options.extrapolation);
  for (int i = 0; i < kBasisCount; ++i) {
    std::vector<double> s(n);
    for (int j = 0; j < n; ++j) s[j] = v[j].col(i).cwiseAbs().maxCoeff();
    for (int j = 0; j < n; ++j) {
      float* texel = &t.texels_[4 * (static_cast<std::size_t>(i) * n + j)];
      if (s[j] > 0.0 && std::isfinite(std::log(s[j]))) {
        for (int c = 0; c < 3; ++c) texel[c] = static_cast<float>(v[j](c, i) / s[j]);
        texel[3] = std::max(static_cast<float>(std::log(s[j])), kLnScaleFloor);
        continue;
      }
      // All channels 0 here: keep the scale of the nearest non-zero node, so that an interval
      // between this node and a lit one fades linearly instead of jumping in ln s.
      texel[3] = kLnScaleFloor;
      for (int d = 1; d < n; ++d) {
        const int l = j - d, r = j + d;
        const bool lit_l = l >= 0 && s[l] > 0.0 && std::isfinite(std::log(s[l]));
        const bool lit_r = r < n && s[r] > 0.0 && std::isfinite(std::log(s[r]));
        if (lit_l || lit_r) {
          texel[3] = std::max(static_cast<float>(std::log(lit_l ? s[l] : s[r])), kLnScaleFloor);
          break;
        }
      }
    }
  }
  return t;
}

double ShiftTable::ratioAt(int j) const {
  // The same float arithmetic as the shader's inverse mapping.
  const float t = static_cast<float>(j) / static_cast<float>(options_.size - 1);
  return std::exp(static_cast<double>(ln_min_) +
                  static_cast<double>(t) * (static_cast<double>(ln_max_) - ln_min_));
}

Eigen::Vector3f ShiftTable::basisRgb(Basis basis, int j) const {
  const float* texel = &texels_[4 * (static_cast<std::size_t>(basis) * options_.size + j)];
  const float s = std::exp(texel[3]);
  return {texel[0] * s, texel[1] * s, texel[2] * s};
}

// Mirrors relcamShiftRgb in shift_glsl.h line by line, in float.
Eigen::Vector3f ShiftTable::evaluate(const Eigen::Vector3f& rgb_in, double ratio_in,
                                     const Options& options) const {
  const float ratio = static_cast<float>(ratio_in);
  if (!(ratio > 0.0f) || std::isinf(ratio)) return Eigen::Vector3f::Zero();
  Eigen::Vector3f rgb = rgb_in;
  for (int c = 0; c < 3; ++c) rgb(c) = std::max(std::isnan(rgb(c)) ? 0.0f : rgb(c), 0.0f);
  const float ln_ratio = std::log(ratio);
  const float ln_gain = options.searchlight ? 4.0f * ln_ratio : 0.0f;
  if (!options.colour_shift) return rgb * std::exp(ln_gain);

  const int n = options_.size;
  const float t = (std::clamp(ln_ratio, ln_min_, ln_max_) - ln_min_) / (ln_max_ - ln_min_);
  const float x = t * static_cast<float>(n - 1);
  const int j0 = std::min(static_cast<int>(x), n - 2);
  const float f = x - static_cast<float>(j0);

  const float r = rgb.x(), g = rgb.y(), b = rgb.z();
  float c_white, c_sec, c_pri;
  int row_sec, row_pri;
  if (r <= g && r <= b) {
    c_white = r;
    row_sec = 1;
    if (g <= b) {
      c_sec = g - r;
      row_pri = 6;
      c_pri = b - g;
    } else {
      c_sec = b - r;
      row_pri = 5;
      c_pri = g - b;
    }
  } else if (g <= r && g <= b) {
    c_white = g;
    row_sec = 2;
    if (r <= b) {
      c_sec = r - g;
      row_pri = 6;
      c_pri = b - r;
    } else {
      c_sec = b - g;
      row_pri = 4;
      c_pri = r - b;
    }
  } else {
    c_white = b;
    row_sec = 3;
    if (r <= g) {
      c_sec = r - b;
      row_pri = 5;
      c_pri = g - r;
    } else {
      c_sec = g - b;
      row_pri = 4;
      c_pri = r - g;
    }
  }

  const auto row = [&](int i) {
    const float* a = &texels_[4 * (static_cast<std::size_t>(i) * n + j0)];
    const float* bb = a + 4;
    return Eigen::Vector4f(mixf(a[0], bb[0], f), mixf(a[1], bb[1], f), mixf(a[2], bb[2], f),
                           mixf(a[3], bb[3], f));
  };
  const Eigen::Vector4f w = row(0), s = row(row_sec), p = row(row_pri);
  Eigen::Vector3f res = c_white * std::exp(w(3) + ln_gain) * w.head<3>() +
                        c_sec * std::exp(s(3) + ln_gain) * s.head<3>() +
                        c_pri * std::exp(p(3) + ln_gain) * p.head<3>();

  const float m = std::min(res.x(), std::min(res.y(), res.z()));
  if (m < 0.0f) {
    if (options.gamut == GamutMap::kDesaturate) {
      const float y = res.x() * kLumaR + res.y() * kLumaG + res.z() * kLumaB;
      res = y > 0.0f
                ? Eigen::Vector3f(
                      (Eigen::Array3f::Constant(y) + (res.array() - y) * (y / (y - m))).matrix())
                : Eigen::Vector3f::Zero();
    }
    res = res.cwiseMax(0.0f);
  }
  return res;
}

TableError ShiftTable::maxError(std::span<const Eigen::Vector3f> colours, int probes_per_interval,
                                Options options, double floor) const {
  options.extrapolation = options_.extrapolation;
  TableError e;
  const int n = options_.size;
  const double ln_lo = ln_min_, ln_hi = ln_max_;
  const double step = (ln_hi - ln_lo) / (n - 1);
  const int per = std::max(probes_per_interval, 0) + 1;
  for (int j = 0; j < n; ++j) {
    for (int q = 0; q < per; ++q) {
      if (j == n - 1 && q > 0) break;
      const double ratio = std::exp(ln_lo + (j + static_cast<double>(q) / per) * step);
      const double gain = options.searchlight ? std::pow(ratio, kSearchlightPower) : 1.0;
      for (std::size_t k = 0; k < colours.size(); ++k) {
        const Eigen::Vector3f exact = shiftRgb(colours[k], ratio, options);
        const Eigen::Vector3f approx = evaluate(colours[k], ratio, options);
        const double ref =
            std::max(static_cast<double>(exact.cwiseAbs().maxCoeff()),
                     floor * gain * static_cast<double>(colours[k].cwiseMax(0.0f).maxCoeff()));
        const double err =
            ref > 0.0 ? (approx - exact).cast<double>().cwiseAbs().maxCoeff() / ref : 0.0;
        ++e.probes;
        if (err > e.max_error || std::isnan(err)) {
          e.max_error = std::isnan(err) ? INFINITY : err;
          e.at_ratio = ratio;
          e.at_colour = static_cast<int>(k);
        }
      }
    }
  }
  return e;
}

}  // namespace relcam::spectral
