// The stitcher's photometry (per-shot gain and a radial vignetting law, fitted in the log
// domain) and its blending into an equirectangular panorama: seams by distance to the image
// border, multiband blending on the equirectangular grid with the horizontal wrap and the
// reflection across the poles (stitch.h, docs/stitch.md).
#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/Dense>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <mutex>
#include <numbers>
#include <thread>

#include "relcam/common/sphere.h"
#include "stitch_internal.h"

namespace relcam::calib::detail {
namespace {

const std::array<float, 256>& srgbToLinear() {
  static const std::array<float, 256> lut = [] {
    std::array<float, 256> t{};
    for (int i = 0; i < 256; ++i) {
      const double s = i / 255.0;
      t[static_cast<std::size_t>(i)] =
          static_cast<float>(s <= 0.04045 ? s / 12.92 : std::pow((s + 0.055) / 1.055, 2.4));
    }
    return t;
  }();
  return lut;
}

/// Bilinear sample of an 8-bit BGR image at relcam pixel coordinates (centres at + 0.5),
/// linear RGB.
Eigen::Vector3f sampleLinear(const cv::Mat& bgr, double u, double v) {
  const auto& lut = srgbToLinear();
  const double x = u - 0.5, y = v - 0.5;
  const int x0 = std::clamp(static_cast<int>(std::floor(x)), 0, bgr.cols - 1);
  const int y0 = std::clamp(static_cast<int>(std::floor(y)), 0, bgr.rows - 1);
  const int x1 = std::min(x0 + 1, bgr.cols - 1), y1 = std::min(y0 + 1, bgr.rows - 1);
  const float fx = static_cast<float>(std::clamp(x - x0, 0.0, 1.0));
  const float fy = static_cast<float>(std::clamp(y - y0, 0.0, 1.0));
  auto px = [&](int xx, int yy) {
    const auto* p = bgr.ptr<std::uint8_t>(yy) + 3 * xx;
    return Eigen::Vector3f(lut[p[2]], lut[p[1]], lut[p[0]]);
  };
  return (1 - fy) * ((1 - fx) * px(x0, y0) + fx * px(x1, y0)) +
         fy * ((1 - fx) * px(x0, y1) + fx * px(x1, y1));
}

/// Where a camera-frame direction lands, if inside the image (with `margin` px to spare).
std::optional<Eigen::Vector2d> landing(const lens::Lens& lens, const Eigen::Vector3d& cam, int w,
                                       int h, double margin) {
  if (!(cam.x() > -0.99)) return std::nullopt;
  const auto p = lens.project(cam);
  if (!p || p->x() < margin || p->y() < margin || p->x() > w - margin || p->y() > h - margin) {
    return std::nullopt;
  }
  return p;
}

double logVignetting(const std::array<double, 4>& b, double x) {
  return x * (b[0] + x * (b[1] + x * (b[2] + x * b[3])));
}

// ---- Images and the equirectangular pyramid ----

struct Img {
  int w = 0, h = 0, c = 0;
  std::vector<float> d;
  Img() = default;
  Img(int w_, int h_, int c_)
      : w(w_),
        h(h_),
        c(c_),
        d(static_cast<std::size_t>(w_) * static_cast<std::size_t>(h_) *
              static_cast<std::size_t>(c_),
          0.0f) {}
  float* at(int x, int y) {
    return d.data() + (static_cast<std::size_t>(y) * static_cast<std::size_t>(w) +
                       static_cast<std::size_t>(x)) *
                          static_cast<std::size_t>(c);
  }
  [[nodiscard]] const float* at(int x, int y) const {
    return d.data() + (static_cast<std::size_t>(y) * static_cast<std::size_t>(w) +
                       static_cast<std::size_t>(x)) *
                          static_cast<std::size_t>(c);
  }
};

/// Boundary of an image window of the panorama: the horizontal wrap (a full-width window),
/// the poles (continued over the zenith/nadir on the opposite meridian) or clamping.
struct Boundary {
  bool wrap = false;
  bool pole_top = false;
  bool pole_bottom = false;
  void map(const Img& im, int& x, int& y) const {
    if (y < 0) {
      if (pole_top) {
        y = -1 - y;
        x += im.w / 2;
      } else {
        y = 0;
      }
    }
    if (y >= im.h) {
      if (pole_bottom) {
        y = 2 * im.h - 1 - y;
        x += im.w / 2;
      } else {
        y = im.h - 1;
      }
    }
    y = std::clamp(y, 0, im.h - 1);
    if (wrap) {
      x %= im.w;
      if (x < 0) x += im.w;
    } else {
      x = std::clamp(x, 0, im.w - 1);
    }
  }
};

constexpr float kK5[5] = {1.0f / 16, 4.0f / 16, 6.0f / 16, 4.0f / 16, 1.0f / 16};

/// Blur by the 5-tap binomial and decimate by two.
Img down(const Img& in, const Boundary& bc) {
  const int w2 = in.w / 2, h2 = in.h / 2, c = in.c;
  Img v(in.w, h2, c);  // vertical pass first (the pole reflection shifts columns)
  for (int y = 0; y < h2; ++y) {
    for (int x = 0; x < in.w; ++x) {
      float* o = v.at(x, y);
      for (int k = 0; k < 5; ++k) {
        int xx = x, yy = 2 * y + k - 2;
        bc.map(in, xx, yy);
        const float* p = in.at(xx, yy);
        for (int ch = 0; ch < c; ++ch) o[ch] += kK5[k] * p[ch];
      }
    }
  }
  Img out(w2, h2, c);
  Boundary hb = bc;
  hb.pole_top = hb.pole_bottom = false;
  for (int y = 0; y < h2; ++y) {
    for (int x = 0; x < w2; ++x) {
      float* o = out.at(x, y);
      for (int k = 0; k < 5; ++k) {
        int xx = 2 * x + k - 2, yy = y;
        hb.map(v, xx, yy);
        const float* p = v.at(xx, yy);
        for (int ch = 0; ch < c; ++ch) o[ch] += kK5[k] * p[ch];
      }
    }
  }
  return out;
}

/// Doubles one axis (rows when `vertical`, else columns) with the binomial interpolation
/// weights (1/8, 3/4, 1/8 at even outputs, 1/2, 1/2 at odd ones).
Img expandAxis(const Img& in, const Boundary& bc, bool vertical) {
  const int w = vertical ? in.w : 2 * in.w, h = vertical ? 2 * in.h : in.h, c = in.c;
  Img out(w, h, c);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const int i = vertical ? y : x, k = i / 2;
      float* o = out.at(x, y);
      auto add = [&](int j, float wgt) {
        int xx = vertical ? x : j, yy = vertical ? j : y;
        bc.map(in, xx, yy);
        const float* p = in.at(xx, yy);
        for (int ch = 0; ch < c; ++ch) o[ch] += wgt * p[ch];
      };
      if (i % 2 == 0) {
        add(k - 1, 0.125f);
        add(k, 0.75f);
        add(k + 1, 0.125f);
      } else {
        add(k, 0.5f);
        add(k + 1, 0.5f);
      }
    }
  }
  return out;
}

/// Expand to twice the size (the binomial interpolation of the Laplacian pyramid): rows over
/// the poles, then columns (wrapping in longitude only).
Img up(const Img& in, const Boundary& bc) {
  const Img v = expandAxis(in, bc, true);
  Boundary hb = bc;
  hb.pole_top = hb.pole_bottom = false;
  return expandAxis(v, hb, false);
}

/// Fills the pixels where `valid` is 0 from coarser levels (pull-push), so that the shot's
/// pyramid has no edge at its footprint's border.
void pullPush(Img& img, const Img& valid, const Boundary& bc, int levels) {
  // Premultiplied: channels 0..c-1 times validity, channel c the validity.
  const int c = img.c;
  Img pre(img.w, img.h, c + 1);
  for (int y = 0; y < img.h; ++y) {
    for (int x = 0; x < img.w; ++x) {
      const float a = valid.at(x, y)[0];
      float* o = pre.at(x, y);
      const float* p = img.at(x, y);
      for (int ch = 0; ch < c; ++ch) o[ch] = a * p[ch];
      o[c] = a;
    }
  }
  std::vector<Img> pyr{pre};
  for (int l = 0; l < levels && pyr.back().w >= 4 && pyr.back().h >= 4; ++l) {
    pyr.push_back(down(pyr.back(), bc));
  }
  // Coarsest: normalise; where nothing is valid use the mean of what is.
  Img& top = pyr.back();
  std::vector<double> mean(static_cast<std::size_t>(c + 1), 0.0);
  for (int y = 0; y < top.h; ++y) {
    for (int x = 0; x < top.w; ++x) {
      for (int ch = 0; ch <= c; ++ch) mean[static_cast<std::size_t>(ch)] += top.at(x, y)[ch];
    }
  }
  for (int y = 0; y < top.h; ++y) {
    for (int x = 0; x < top.w; ++x) {
      float* p = top.at(x, y);
      const float a = p[c];
      for (int ch = 0; ch < c; ++ch) {
        p[ch] = a > 1e-6f ? p[ch] / a
                          : (mean[static_cast<std::size_t>(c)] > 0
                                 ? static_cast<float>(mean[static_cast<std::size_t>(ch)] /
                                                      mean[static_cast<std::size_t>(c)])
                                 : 0.0f);
      }
      p[c] = 1.0f;
    }
  }
  for (std::size_t l = pyr.size() - 1; l > 0; --l) {
    const Img coarse = up(pyr[l], bc);
    Img& fine = pyr[l - 1];
    for (int y = 0; y < fine.h; ++y) {
      for (int x = 0; x < fine.w; ++x) {
        float* p = fine.at(x, y);
        const float* q = coarse.at(std::min(x, coarse.w - 1), std::min(y, coarse.h - 1));
        const float a = std::min(1.0f, p[c]);
        for (int ch = 0; ch < c; ++ch) {
          const float own = p[c] > 1e-6f ? p[ch] / p[c] : 0.0f;
          p[ch] = a * own + (1 - a) * q[ch];
        }
        p[c] = 1.0f;
      }
    }
  }
  for (int y = 0; y < img.h; ++y) {
    for (int x = 0; x < img.w; ++x) {
      const float* p = pyr[0].at(x, y);
      float* o = img.at(x, y);
      for (int ch = 0; ch < c; ++ch) o[ch] = p[ch];
    }
  }
}

template <class F>
void parallelRows(int rows, int threads, F&& f) {
  const int t = std::max(1, std::min(threads, rows));
  if (t == 1) {
    for (int y = 0; y < rows; ++y) f(y);
    return;
  }
  std::atomic<int> next{0};
  std::vector<std::thread> pool;
  for (int k = 0; k < t; ++k) {
    pool.emplace_back([&] {
      for (int y = next++; y < rows; y = next++) f(y);
    });
  }
  for (auto& th : pool) th.join();
}

}  // namespace

double thetaMax(const lens::Lens& lens, int width, int height) {
  double m = 0;
  for (const auto& px : {Eigen::Vector2d(0, 0), Eigen::Vector2d(width, 0),
                         Eigen::Vector2d(0, height), Eigen::Vector2d(width, height)}) {
    const auto r = lens.unproject(px);
    if (r) m = std::max(m, std::acos(std::clamp(r->x(), -1.0, 1.0)));
  }
  return m > 0 ? m : 0.5 * std::numbers::pi;
}

Photometry fitPhotometry(const std::vector<PlacedShot>& shots, const lens::Lens& lens, int width,
                         int height, double theta_max, bool exposure, bool vignetting) {
  const std::size_t n = shots.size();
  Photometry ph;
  ph.gain.assign(n, 1.0);
  for (std::size_t i = 0; i < n; ++i) ph.gain[i] = shots[i].exposure;
  if (n == 0 || (!exposure && !vignetting)) return ph;
  // Brightness of Fibonacci-sphere directions seen by two shots.
  struct Row {
    std::size_t a, b;
    double xa, xb, dlog;
  };
  std::vector<Row> rows;
  const std::size_t dirs = std::max<std::size_t>(4000, 800 * n);
  const double golden = std::numbers::pi * (3.0 - std::sqrt(5.0));
  const double cos_max = std::cos(theta_max);
  const double inv_t2 = 1.0 / (theta_max * theta_max);
  struct Seen {
    std::size_t shot;
    double x, logy;
  };
  std::vector<Seen> seen;
  for (std::size_t k = 0; k < dirs; ++k) {
    const double z = 1.0 - 2.0 * (static_cast<double>(k) + 0.5) / static_cast<double>(dirs);
    const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
    const double phi = golden * static_cast<double>(k);
    const Eigen::Vector3d d(r * std::cos(phi), r * std::sin(phi), z);
    seen.clear();
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d cam = shots[i].rotation.transpose() * d;
      if (cam.x() < cos_max - 0.01) continue;
      const auto p = landing(lens, cam, width, height, 2.0);
      if (!p) continue;
      const Eigen::Vector3f c = sampleLinear(*shots[i].bgr, p->x(), p->y());
      const double y = 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
      if (y < 0.01 || y > 0.9) continue;
      const double th = std::acos(std::clamp(cam.x(), -1.0, 1.0));
      seen.push_back({i, th * th * inv_t2, std::log(y)});
    }
    for (std::size_t u = 0; u < seen.size(); ++u) {
      for (std::size_t v = u + 1; v < seen.size(); ++v) {
        rows.push_back(
            {seen[u].shot, seen[v].shot, seen[u].x, seen[v].x, seen[u].logy - seen[v].logy});
      }
    }
  }
  ph.samples = rows.size();
  if (rows.empty()) return ph;
  // Unknowns: G_i = log gain_i (n), b_1..b_4. IRLS with a Huber weight on the log residual.
  const int m = static_cast<int>(n) + 4;
  Eigen::VectorXd sol = Eigen::VectorXd::Zero(m);
  for (std::size_t i = 0; i < n; ++i) sol[static_cast<int>(i)] = std::log(shots[i].exposure);
  std::vector<double> wgt(rows.size(), 1.0);
  const double huber = 0.05;
  for (int iter = 0; iter < 6; ++iter) {
    Eigen::MatrixXd a = Eigen::MatrixXd::Zero(m, m);
    Eigen::VectorXd rhs = Eigen::VectorXd::Zero(m);
    for (std::size_t k = 0; k < rows.size(); ++k) {
      const Row& r = rows[k];
      // dlog = G_a - G_b + f(x_a) - f(x_b): six non-zero coefficients.
      std::array<int, 6> idx{static_cast<int>(r.a),   static_cast<int>(r.b),
                             static_cast<int>(n),     static_cast<int>(n) + 1,
                             static_cast<int>(n) + 2, static_cast<int>(n) + 3};
      std::array<double, 6> j{1.0, -1.0, 0, 0, 0, 0};
      double pa = r.xa, pb = r.xb;
      for (std::size_t q = 0; q < 4; ++q) {
        j[2 + q] = pa - pb;
        pa *= r.xa;
        pb *= r.xb;
      }
      for (std::size_t u = 0; u < 6; ++u) {
        rhs[idx[u]] += wgt[k] * j[u] * r.dlog;
        for (std::size_t v = 0; v < 6; ++v) a(idx[u], idx[v]) += wgt[k] * j[u] * j[v];
      }
    }
    const double anchor =
        exposure ? 1e-3 * static_cast<double>(rows.size()) / static_cast<double>(n) : 1e9;
    for (std::size_t i = 0; i < n; ++i) {
      const int u = static_cast<int>(i);
      a(u, u) += anchor;
      rhs[u] += anchor * std::log(shots[i].exposure);
    }
    // Gauge: sum of G equals the sum of the recorded log exposures.
    const double gauge = 1e3 * static_cast<double>(rows.size());
    double target = 0;
    for (std::size_t i = 0; i < n; ++i) target += std::log(shots[i].exposure);
    for (std::size_t u = 0; u < n; ++u) {
      rhs[static_cast<int>(u)] += gauge * target / static_cast<double>(n);
      for (std::size_t v = 0; v < n; ++v) {
        a(static_cast<int>(u), static_cast<int>(v)) +=
            gauge / static_cast<double>(n * n) * static_cast<double>(n);
      }
    }
    const double ridge = vignetting ? 1e-6 * static_cast<double>(rows.size()) : 1e12;
    for (int q = 0; q < 4; ++q) a(static_cast<int>(n) + q, static_cast<int>(n) + q) += ridge;
    sol = a.ldlt().solve(rhs);
    double ss = 0, sw = 0;
    for (std::size_t k = 0; k < rows.size(); ++k) {
      const Row& r = rows[k];
      double pa = r.xa, pb = r.xb, f = 0;
      for (int q = 0; q < 4; ++q) {
        f += sol[static_cast<int>(n) + q] * (pa - pb);
        pa *= r.xa;
        pb *= r.xb;
      }
      const double e = r.dlog - (sol[static_cast<int>(r.a)] - sol[static_cast<int>(r.b)] + f);
      wgt[k] = std::abs(e) <= huber ? 1.0 : huber / std::abs(e);
      ss += wgt[k] * e * e;
      sw += wgt[k];
    }
    ph.rms_log = sw > 0 ? std::sqrt(ss / sw) : 0.0;
  }
  for (std::size_t i = 0; i < n; ++i) ph.gain[i] = std::exp(sol[static_cast<int>(i)]);
  for (int q = 0; q < 4; ++q) ph.b[static_cast<std::size_t>(q)] = sol[static_cast<int>(n) + q];
  return ph;
}

BlendOutput blendPanorama(const std::vector<PlacedShot>& shots, const lens::Lens& lens, int width,
                          int height, const Photometry& photo, double theta_max, int pano_width,
                          int bands, int threads) {
  BlendOutput out;
  const int levels = std::clamp(bands, 0, 8);
  const int align = 1 << (levels + 1);
  const int W = std::max(align * 2, (pano_width + align - 1) / align * align);  // as stitchWidth
  const int H = W / 2;
  const std::size_t n = shots.size();
  const double cos_max = std::cos(theta_max);
  const double inv_t2 = 1.0 / (theta_max * theta_max);
  std::vector<double> sin_yaw(static_cast<std::size_t>(W)), cos_yaw(static_cast<std::size_t>(W));
  for (int x = 0; x < W; ++x) {
    const double yaw = ((x + 0.5) / W - 0.5) * 2.0 * std::numbers::pi;
    sin_yaw[static_cast<std::size_t>(x)] = std::sin(yaw);
    cos_yaw[static_cast<std::size_t>(x)] = std::cos(yaw);
  }
  auto dir = [&](int x, int y) {
    const double pitch = (0.5 - (y + 0.5) / H) * std::numbers::pi;
    const double cp = std::cos(pitch);
    return Eigen::Vector3d(cp * cos_yaw[static_cast<std::size_t>(x)],
                           -cp * sin_yaw[static_cast<std::size_t>(x)], std::sin(pitch));
  };
  // Rows each shot can touch: its footprint's pitch range (the border's directions, the poles
  // when inside).
  std::vector<std::pair<int, int>> row_range(n);
  for (std::size_t i = 0; i < n; ++i) {
    double lo = 90, hi = -90;
    for (int k = 0; k <= 64; ++k) {
      const double t = k / 64.0;
      for (const Eigen::Vector2d& px :
           {Eigen::Vector2d(t * width, 0), Eigen::Vector2d(t * width, height),
            Eigen::Vector2d(0, t * height), Eigen::Vector2d(width, t * height)}) {
        const auto r = lens.unproject(px);
        if (!r) continue;
        const double p = radToDeg(yawPitchFromDirection(shots[i].rotation * *r).pitch);
        lo = std::min(lo, p);
        hi = std::max(hi, p);
      }
    }
    if (landing(lens, shots[i].rotation.transpose() * Eigen::Vector3d::UnitZ(), width, height, 0)) {
      hi = 90;
    }
    if (landing(lens, shots[i].rotation.transpose() * -Eigen::Vector3d::UnitZ(), width, height,
                0)) {
      lo = -90;
    }
    const int y0 = std::clamp(static_cast<int>(std::floor((0.5 - (hi + 1) / 180.0) * H)), 0, H);
    const int y1 = std::clamp(static_cast<int>(std::ceil((0.5 - (lo - 1) / 180.0) * H)), 0, H);
    row_range[i] = {y0, y1};
  }
  // Seams: each direction to the shot that sees it farthest from its image border.
  std::vector<std::int16_t> label(static_cast<std::size_t>(W) * static_cast<std::size_t>(H), -1);
  parallelRows(H, threads, [&](int y) {
    for (int x = 0; x < W; ++x) {
      const Eigen::Vector3d d = dir(x, y);
      double best = -1;
      int who = -1;
      for (std::size_t i = 0; i < n; ++i) {
        if (y < row_range[i].first || y >= row_range[i].second) continue;
        const Eigen::Vector3d cam = shots[i].rotation.transpose() * d;
        if (cam.x() < cos_max - 0.01) continue;
        const auto p = landing(lens, cam, width, height, 0.5);
        if (!p) continue;
        const double s = std::min({p->x(), width - p->x(), p->y(), height - p->y()});
        if (s > best) {
          best = s;
          who = static_cast<int>(i);
        }
      }
      label[static_cast<std::size_t>(y) * static_cast<std::size_t>(W) +
            static_cast<std::size_t>(x)] = static_cast<std::int16_t>(who);
    }
  });
  // Coverage by solid angle and the holes.
  double covered = 0, total = 0;
  Eigen::Vector3d hole_sum = Eigen::Vector3d::Zero();
  double hole_w = 0;
  std::vector<int> lab_y0(n, H), lab_y1(n, -1);
  std::vector<std::vector<char>> cols(n, std::vector<char>(static_cast<std::size_t>(W), 0));
  for (int y = 0; y < H; ++y) {
    const double cw = std::cos((0.5 - (y + 0.5) / H) * std::numbers::pi);
    for (int x = 0; x < W; ++x) {
      const int l = label[static_cast<std::size_t>(y) * static_cast<std::size_t>(W) +
                          static_cast<std::size_t>(x)];
      total += cw;
      if (l >= 0) {
        covered += cw;
        const auto li = static_cast<std::size_t>(l);
        lab_y0[li] = std::min(lab_y0[li], y);
        lab_y1[li] = std::max(lab_y1[li], y);
        cols[li][static_cast<std::size_t>(x)] = 1;
      } else {
        hole_sum += cw * dir(x, y);
        hole_w += cw;
      }
    }
  }
  out.coverage = total > 0 ? covered / total : 0.0;
  if (hole_w > 0) {
    const YawPitch yp =
        yawPitchFromDirection(hole_sum.norm() > 1e-9 * hole_w ? Eigen::Vector3d(hole_sum / hole_w)
                                                              : Eigen::Vector3d::UnitX());
    out.holes.push_back(fmt::format(
        "coverage hole: {:.3f} % of the sphere is seen by no shot (centred near yaw {:.1f} deg, "
        "pitch {:.1f} deg); alpha is 0 there",
        100.0 * (1.0 - out.coverage), radToDeg(yp.yaw), radToDeg(yp.pitch)));
  }

  // Multiband blending: accumulate each shot's Laplacian pyramid weighted by its seam mask's
  // Gaussian pyramid.
  std::vector<Img> acc, wacc;
  for (int l = 0; l <= levels; ++l) {
    acc.emplace_back(W >> l, H >> l, 3);
    wacc.emplace_back(W >> l, H >> l, 1);
  }
  // Shots are warped and decomposed in parallel but added to the accumulators in shot order, so
  // the float sums (and the panorama's bytes) do not depend on thread scheduling.
  std::mutex acc_mutex;
  std::condition_variable acc_turn;
  std::size_t next_acc = 0;
  auto inTurn = [&](std::size_t i, auto&& add) {
    std::unique_lock lock(acc_mutex);
    acc_turn.wait(lock, [&] { return next_acc == i; });
    add();
    next_acc = i + 1;
    acc_turn.notify_all();
  };
  const int margin = 4 << levels;
  const int step = 1 << levels;
  std::atomic<std::size_t> next_shot{0};
  auto work = [&] {
    for (std::size_t i = next_shot++; i < n; i = next_shot++) {
      if (lab_y1[i] < 0) {
        inTurn(i, [] {});
        continue;
      }
      // The window: rows and (circular) columns of its seam region, with a margin, aligned.
      int y0 = std::max(0, (lab_y0[i] - margin) / step * step);
      int y1 = std::min(H, ((lab_y1[i] + 1 + margin + step - 1) / step) * step);
      // Largest circular gap of unused columns.
      int gap_start = 0, gap_len = 0;
      {
        const auto& c = cols[i];
        int run = 0, run_start = 0;
        for (int k = 0; k < 2 * W; ++k) {
          if (!c[static_cast<std::size_t>(k % W)]) {
            if (run == 0) run_start = k;
            ++run;
            if (run > gap_len && run <= W) {
              gap_len = run;
              gap_start = run_start;
            }
          } else {
            run = 0;
          }
        }
      }
      int c0 = 0, cw = W;
      bool wrap = true;
      const int used = W - gap_len;
      if (used + 2 * margin + 2 * step < W) {
        const int first = (gap_start + gap_len) % W;  // first used column
        c0 = ((first - margin) % W + W) % W / step * step;
        cw = std::min(W, ((used + 2 * margin + 2 * step) + step - 1) / step * step);
        wrap = cw == W;
        if (wrap) c0 = 0;
      }
      Boundary bc;
      bc.wrap = wrap;
      bc.pole_top = wrap && y0 == 0;
      bc.pole_bottom = wrap && y1 == H;
      const int rows = y1 - y0;
      Img warped(cw, rows, 3), valid(cw, rows, 1), mask(cw, rows, 1);
      const Eigen::Matrix3d rt = shots[i].rotation.transpose();
      const double g = photo.gain[i];
      for (int yy = 0; yy < rows; ++yy) {
        for (int xx = 0; xx < cw; ++xx) {
          const int x = (c0 + xx) % W, y = y0 + yy;
          const Eigen::Vector3d cam = rt * dir(x, y);
          if (label[static_cast<std::size_t>(y) * static_cast<std::size_t>(W) +
                    static_cast<std::size_t>(x)] == static_cast<int>(i)) {
            mask.at(xx, yy)[0] = 1.0f;
          }
          if (cam.x() < cos_max - 0.01) continue;
          const auto p = landing(lens, cam, width, height, 0.0);
          if (!p) continue;
          const double th = std::acos(std::clamp(cam.x(), -1.0, 1.0));
          const double corr = 1.0 / (g * std::exp(logVignetting(photo.b, th * th * inv_t2)));
          const Eigen::Vector3f c = sampleLinear(*shots[i].bgr, p->x(), p->y());
          float* o = warped.at(xx, yy);
          for (int ch = 0; ch < 3; ++ch) o[ch] = static_cast<float>(c[ch] * corr);
          valid.at(xx, yy)[0] = 1.0f;
        }
      }
      if (levels == 0) {
        inTurn(i, [&] {
          for (int yy = 0; yy < rows; ++yy) {
            for (int xx = 0; xx < cw; ++xx) {
              const float m = mask.at(xx, yy)[0];
              if (m == 0) continue;
              const int x = (c0 + xx) % W;
              float* a = acc[0].at(x, y0 + yy);
              for (int ch = 0; ch < 3; ++ch) a[ch] += m * warped.at(xx, yy)[ch];
              wacc[0].at(x, y0 + yy)[0] += m;
            }
          }
        });
        continue;
      }
      pullPush(warped, valid, bc, levels + 2);
      std::vector<Img> gp{warped}, mp{mask};
      for (int l = 0; l < levels; ++l) {
        gp.push_back(down(gp.back(), bc));
        mp.push_back(down(mp.back(), bc));
      }
      std::vector<Img> lap(static_cast<std::size_t>(levels) + 1);
      for (int l = 0; l < levels; ++l) {
        const Img u = up(gp[static_cast<std::size_t>(l) + 1], bc);
        Img& lp = lap[static_cast<std::size_t>(l)];
        lp = gp[static_cast<std::size_t>(l)];
        for (std::size_t k = 0; k < lp.d.size(); ++k) lp.d[k] -= u.d[k];
      }
      lap[static_cast<std::size_t>(levels)] = gp[static_cast<std::size_t>(levels)];
      inTurn(i, [&] {
        for (int l = 0; l <= levels; ++l) {
          const Img& lp = lap[static_cast<std::size_t>(l)];
          const Img& mk = mp[static_cast<std::size_t>(l)];
          const int wl = W >> l;
          for (int yy = 0; yy < lp.h; ++yy) {
            for (int xx = 0; xx < lp.w; ++xx) {
              const float m = mk.at(xx, yy)[0];
              if (m <= 0) continue;
              const int x = ((c0 >> l) + xx) % wl, y = (y0 >> l) + yy;
              float* a = acc[static_cast<std::size_t>(l)].at(x, y);
              const float* v = lp.at(xx, yy);
              for (int ch = 0; ch < 3; ++ch) a[ch] += m * v[ch];
              wacc[static_cast<std::size_t>(l)].at(x, y)[0] += m;
            }
          }
        }
      });
    }
  };
  {
    std::vector<std::thread> pool;
    const int t = std::max(1, std::min<int>(threads, static_cast<int>(n)));
    for (int k = 0; k < t; ++k) pool.emplace_back(work);
    for (auto& th : pool) th.join();
  }
  // Collapse.
  Boundary full;
  full.wrap = full.pole_top = full.pole_bottom = true;
  auto normalised = [&](int l) {
    Img im = acc[static_cast<std::size_t>(l)];
    const Img& wv = wacc[static_cast<std::size_t>(l)];
    for (int y = 0; y < im.h; ++y) {
      for (int x = 0; x < im.w; ++x) {
        const float wgt = wv.at(x, y)[0];
        float* p = im.at(x, y);
        for (int ch = 0; ch < 3; ++ch) p[ch] = wgt > 1e-6f ? p[ch] / wgt : 0.0f;
      }
    }
    return im;
  };
  Img res = normalised(levels);
  for (int l = levels - 1; l >= 0; --l) {
    Img u = up(res, full);
    const Img lv = normalised(l);
    for (std::size_t k = 0; k < u.d.size(); ++k) u.d[k] += lv.d[k];
    res = std::move(u);
  }
  out.panorama.width = W;
  out.panorama.height = H;
  out.panorama.rgba.assign(static_cast<std::size_t>(W) * static_cast<std::size_t>(H) * 4, 0.0f);
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      const std::size_t k =
          static_cast<std::size_t>(y) * static_cast<std::size_t>(W) + static_cast<std::size_t>(x);
      if (label[k] < 0) continue;
      const float* p = res.at(x, y);
      float* o = out.panorama.rgba.data() + 4 * k;
      for (int ch = 0; ch < 3; ++ch) o[ch] = std::max(0.0f, p[ch]);
      o[3] = 1.0f;
    }
  }
  return out;
}

}  // namespace relcam::calib::detail
