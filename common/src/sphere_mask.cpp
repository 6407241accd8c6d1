#include "relcam/common/sphere_mask.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>

namespace relcam {
namespace {

constexpr double kPi = std::numbers::pi;
/// Slack on every "within" test: rounding must never drop a cell on the boundary.
constexpr double kSlackRad = 1e-9;

/// Largest yaw difference at which a point at pitch `pj` lies within `dist` of a point at pitch
/// `ps`: negative when none does, >= pi when every yaw does.
double yawReach(double ps, double pj, double dist) {
  if (dist >= kPi) return kPi;
  const double cc = std::cos(ps) * std::cos(pj);
  const double num = std::cos(dist) - std::sin(ps) * std::sin(pj);
  if (cc < 1e-15) return num <= 0.0 ? kPi : -1.0;  // one of them at a pole: yaw does not matter
  const double q = num / cc;
  if (q <= -1.0) return kPi;
  if (q > 1.0) return -1.0;
  return std::acos(q);
}

}  // namespace

Expected<SphereMask> SphereMask::make(int width) {
  if (width < kMinWidth || width > kMaxWidth || width % 2 != 0) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("sphere mask width {}: need an even number in {}..{}", width, kMinWidth,
                            kMaxWidth));
  }
  SphereMask m;
  m.width_ = width;
  m.height_ = width / 2;
  m.cells_.assign(std::size_t(width) * std::size_t(m.height_), 0);
  m.radius_.resize(std::size_t(m.height_));
  const double dl = 2.0 * kPi / width;
  for (int j = 0; j < m.height_; ++j) {
    // The farthest point of a latitude-longitude cell from its centre is a corner (distance
    // along a parallel grows with the yaw difference; along a meridian it has no interior
    // maximum), so the circumradius is the larger of the top and bottom corner distances.
    const double top = kPi / 2 - j * (kPi / m.height_);
    const double bottom = kPi / 2 - (j + 1) * (kPi / m.height_);
    const Vec3 c = directionFromYawPitch(0.0, m.rowPitch(j));
    const double r = std::max(angleBetween(c, directionFromYawPitch(dl / 2, top)),
                              angleBetween(c, directionFromYawPitch(dl / 2, bottom)));
    m.radius_[std::size_t(j)] = r + kSlackRad;
  }
  return m;
}

double SphereMask::cellAngle() const { return width_ > 0 ? 2.0 * kPi / width_ : 0.0; }

double SphereMask::rowPitch(int j) const { return kPi / 2 - (j + 0.5) * (kPi / height_); }

double SphereMask::maxRadius() const {
  return radius_.empty() ? 0.0 : *std::max_element(radius_.begin(), radius_.end());
}

std::pair<int, int> SphereMask::cellOf(const Vec3& d) const {
  const Eigen::Vector2d uv = equirectFromDirection(d);
  const int i = std::clamp(static_cast<int>(std::floor(uv.x() * width_)), 0, width_ - 1);
  const int j = std::clamp(static_cast<int>(std::floor(uv.y() * height_)), 0, height_ - 1);
  return {i, j};
}

Vec3 SphereMask::cellCentre(int i, int j) const {
  return directionFromYawPitch(((i + 0.5) / width_ - 0.5) * 2.0 * kPi, rowPitch(j));
}

double SphereMask::cellSolidAngle(int j) const {
  const double top = kPi / 2 - j * (kPi / height_);
  const double bottom = kPi / 2 - (j + 1) * (kPi / height_);
  return (2.0 * kPi / width_) * (std::sin(top) - std::sin(bottom));
}

void SphereMask::set(const Vec3& d) {
  if (cells_.empty()) return;
  const auto [i, j] = cellOf(d);
  setCell(i, j);
}

bool SphereMask::test(const Vec3& d) const {
  if (cells_.empty()) return false;
  const auto [i, j] = cellOf(d);
  return cell(i, j);
}

void SphereMask::fill(bool value) { std::fill(cells_.begin(), cells_.end(), value ? 1 : 0); }

void SphereMask::addCap(const Vec3& centre, double radius) {
  if (cells_.empty() || !(radius >= 0.0)) return;
  const YawPitch s = yawPitchFromDirection(centre);
  const double dphi = kPi / height_, dl = 2.0 * kPi / width_;
  const double reach = radius + maxRadius() + kSlackRad;
  const int j0 = std::max(0, static_cast<int>(std::floor((kPi / 2 - s.pitch - reach) / dphi)) - 1);
  const int j1 =
      std::min(height_ - 1, static_cast<int>(std::ceil((kPi / 2 - s.pitch + reach) / dphi)) + 1);
  for (int j = j0; j <= j1; ++j) {
    const double d = yawReach(s.pitch, rowPitch(j), radius + cellRadius(j) + kSlackRad);
    if (d < 0.0) continue;
    std::uint8_t* row = &cells_[std::size_t(j) * std::size_t(width_)];
    if (d >= kPi) {
      std::fill(row, row + width_, 1);
      continue;
    }
    // Columns whose centre yaw (i + 1/2) dl - pi lies within d of the centre's yaw.
    const long lo = static_cast<long>(std::ceil((s.yaw - d + kPi) / dl - 0.5 - kSlackRad));
    const long hi = static_cast<long>(std::floor((s.yaw + d + kPi) / dl - 0.5 + kSlackRad));
    if (hi - lo + 1 >= width_) {
      std::fill(row, row + width_, 1);
      continue;
    }
    for (long k = lo; k <= hi; ++k) row[((k % width_) + width_) % width_] = 1;
  }
}

void SphereMask::markSpan(std::vector<std::int32_t>& diff, int js, int a, int b, int j,
                          double dist) const {
  const double d = yawReach(rowPitch(js), rowPitch(j), dist);
  if (d < 0.0) return;
  std::int32_t* row = &diff[std::size_t(j) * std::size_t(width_ + 1)];
  long lo = 0, hi = width_ - 1;
  if (d < kPi) {
    // Source and target centres share the column grid: whole columns of yaw difference.
    const long k = static_cast<long>(std::floor(d / (2.0 * kPi / width_) + kSlackRad));
    lo = a - k;
    hi = b + k;
  }
  if (hi - lo + 1 >= width_) {
    lo = 0;
    hi = width_ - 1;
  }
  const long start = ((lo % width_) + width_) % width_;
  const long len = hi - lo + 1;
  if (start + len <= width_) {
    row[start] += 1;
    row[start + len] -= 1;
  } else {
    row[start] += 1;
    row[width_] -= 1;
    row[0] += 1;
    row[start + len - width_] -= 1;
  }
}

void SphereMask::applyDiff(const std::vector<std::int32_t>& diff) {
  for (int j = 0; j < height_; ++j) {
    const std::int32_t* d = &diff[std::size_t(j) * std::size_t(width_ + 1)];
    std::uint8_t* row = &cells_[std::size_t(j) * std::size_t(width_)];
    std::int32_t sum = 0;
    for (int i = 0; i < width_; ++i) {
      sum += d[i];
      if (sum > 0) row[i] = 1;
    }
  }
}

void SphereMask::dilate(double radius) {
  if (cells_.empty() || !(radius > 0.0)) return;
  const double dphi = kPi / height_;
  std::vector<std::int32_t> diff(std::size_t(height_) * std::size_t(width_ + 1), 0);
  const double rmax = maxRadius();
  std::vector<std::pair<int, int>> runs;
  for (int js = 0; js < height_; ++js) {
    runs.clear();
    const std::uint8_t* row = &cells_[std::size_t(js) * std::size_t(width_)];
    for (int i = 0; i < width_;) {
      if (!row[i]) {
        ++i;
        continue;
      }
      int e = i;
      while (e + 1 < width_ && row[e + 1]) ++e;
      runs.emplace_back(i, e);
      i = e + 1;
    }
    if (runs.empty()) continue;
    const int reach_rows = static_cast<int>(std::ceil((radius + 2.0 * rmax) / dphi)) + 1;
    const int j0 = std::max(0, js - reach_rows), j1 = std::min(height_ - 1, js + reach_rows);
    for (int j = j0; j <= j1; ++j) {
      // Region within `radius` of a source cell: target centres within radius plus both
      // circumradii of a source centre.
      const double dist = radius + cellRadius(js) + cellRadius(j) + kSlackRad;
      for (const auto& [a, b] : runs) markSpan(diff, js, a, b, j, dist);
    }
  }
  applyDiff(diff);
}

SphereMask SphereMask::dilated(double radius) const {
  SphereMask m = *this;
  m.dilate(radius);
  return m;
}

Expected<void> SphereMask::unite(const SphereMask& other) {
  if (other.width_ != width_) {
    return fail(
        ErrorCode::kInvalidArgument,
        fmt::format("sphere masks of width {} and {} cannot be united", width_, other.width_));
  }
  for (std::size_t k = 0; k < cells_.size(); ++k) cells_[k] |= other.cells_[k];
  return {};
}

Expected<SphereMask> SphereMask::coarsened(int factor) const {
  if (factor < 1 || height_ % factor != 0 || width_ / factor < kMinWidth) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("cannot coarsen a {}x{} sphere mask by {}", width_, height_, factor));
  }
  auto m = make(width_ / factor);
  if (!m) return m;
  for (int j = 0; j < height_; ++j) {
    for (int i = 0; i < width_; ++i) {
      if (cell(i, j)) m->setCell(i / factor, j / factor);
    }
  }
  return m;
}

std::size_t SphereMask::count() const {
  return static_cast<std::size_t>(std::count(cells_.begin(), cells_.end(), std::uint8_t{1}));
}

double SphereMask::coverage() const {
  if (cells_.empty()) return 0.0;
  double sum = 0.0;
  for (int j = 0; j < height_; ++j) {
    const std::uint8_t* row = &cells_[std::size_t(j) * std::size_t(width_)];
    sum += cellSolidAngle(j) * double(std::count(row, row + width_, std::uint8_t{1}));
  }
  return std::clamp(sum / (4.0 * kPi), 0.0, 1.0);
}

// --- serialisation ---------------------------------------------------------------------------

namespace {
constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

void putVarint(std::vector<std::uint8_t>& out, std::uint64_t v) {
  while (v >= 0x80) {
    out.push_back(static_cast<std::uint8_t>((v & 0x7F) | 0x80));
    v >>= 7;
  }
  out.push_back(static_cast<std::uint8_t>(v));
}
}  // namespace

std::string base64Encode(const std::vector<std::uint8_t>& bytes) {
  std::string s;
  s.reserve((bytes.size() + 2) / 3 * 4);
  for (std::size_t k = 0; k < bytes.size(); k += 3) {
    const std::uint32_t b0 = bytes[k];
    const std::uint32_t b1 = k + 1 < bytes.size() ? bytes[k + 1] : 0;
    const std::uint32_t b2 = k + 2 < bytes.size() ? bytes[k + 2] : 0;
    const std::uint32_t v = (b0 << 16) | (b1 << 8) | b2;
    s += kAlphabet[(v >> 18) & 63];
    s += kAlphabet[(v >> 12) & 63];
    s += k + 1 < bytes.size() ? kAlphabet[(v >> 6) & 63] : '=';
    s += k + 2 < bytes.size() ? kAlphabet[v & 63] : '=';
  }
  return s;
}

Expected<std::vector<std::uint8_t>> base64Decode(std::string_view text) {
  auto bad = [] { return fail(ErrorCode::kCorrupt, "invalid base64"); };
  if (text.size() % 4 != 0) return bad();
  std::vector<std::uint8_t> out;
  out.reserve(text.size() / 4 * 3);
  auto value = [](char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+') return 62;
    if (c == '/') return 63;
    return -1;
  };
  for (std::size_t k = 0; k < text.size(); k += 4) {
    const bool last = k + 4 == text.size();
    const int pad = last ? (text[k + 3] == '=' ? (text[k + 2] == '=' ? 2 : 1) : 0) : 0;
    std::uint32_t v = 0;
    for (int c = 0; c < 4; ++c) {
      const int x = c >= 4 - pad ? 0 : value(text[k + std::size_t(c)]);
      if (x < 0) return bad();
      v = (v << 6) | std::uint32_t(x);
    }
    out.push_back(static_cast<std::uint8_t>(v >> 16));
    if (pad < 2) out.push_back(static_cast<std::uint8_t>((v >> 8) & 0xFF));
    if (pad < 1) out.push_back(static_cast<std::uint8_t>(v & 0xFF));
  }
  return out;
}

nlohmann::json SphereMask::toJson() const {
  std::vector<std::uint8_t> bytes;
  std::uint8_t current = 0;
  std::uint64_t run = 0;
  for (std::uint8_t c : cells_) {
    if (c == current) {
      ++run;
      continue;
    }
    putVarint(bytes, run);
    current = c;
    run = 1;
  }
  putVarint(bytes, run);
  return {{"format", "relcam.sphere_mask"},
          {"version", 1},
          {"width", width_},
          {"height", height_},
          {"encoding", "rle-varint-base64"},
          {"data", base64Encode(bytes)}};
}

Expected<SphereMask> SphereMask::fromJson(const nlohmann::json& j) {
  auto corrupt = [](std::string m) { return fail(ErrorCode::kCorrupt, "sphere mask: " + m); };
  try {
    if (j.at("format").get<std::string>() != "relcam.sphere_mask") return corrupt("wrong format");
    if (j.at("version").get<int>() != 1) return corrupt("unsupported version");
    if (j.at("encoding").get<std::string>() != "rle-varint-base64") {
      return corrupt("unsupported encoding");
    }
    const int w = j.at("width").get<int>(), h = j.at("height").get<int>();
    if (h * 2 != w) return corrupt(fmt::format("{}x{} is not 2:1", w, h));
    auto m = make(w);
    if (!m) return corrupt(m.error().message);
    auto bytes = base64Decode(j.at("data").get<std::string>());
    if (!bytes) return corrupt(bytes.error().message);
    const std::uint64_t total = m->cells_.size();
    std::uint64_t pos = 0;
    std::uint8_t value = 0;
    std::size_t k = 0;
    while (k < bytes->size()) {
      std::uint64_t run = 0;
      int shift = 0;
      for (;;) {
        if (k >= bytes->size() || shift > 56) return corrupt("truncated run length");
        const std::uint8_t b = (*bytes)[k++];
        run |= std::uint64_t(b & 0x7F) << shift;
        shift += 7;
        if (!(b & 0x80)) break;
      }
      if (run > total - pos) return corrupt("runs exceed the mask's cells");
      std::fill_n(m->cells_.begin() + std::ptrdiff_t(pos), run, value);
      pos += run;
      value ^= 1;
    }
    if (pos != total) {
      return corrupt(fmt::format("runs cover {} of {} cells", pos, total));
    }
    return m;
  } catch (const nlohmann::json::exception& e) {
    return corrupt(e.what());
  }
}

}  // namespace relcam
