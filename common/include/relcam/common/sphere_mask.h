#pragma once
// A set of directions on the sphere: an equirectangular bitmap of cells in the conventions of
// common/sphere.h (row 0 touches the zenith, the centre column is yaw 0, yaw grows to the
// right). Cell (i, j) of a W x H mask (H = W / 2) covers
//   yaw   in [(i / W - 1/2) 2 pi, ((i + 1) / W - 1/2) 2 pi),
//   pitch in [pi/2 - (j + 1) pi / H, pi/2 - j pi / H],
// and a direction is in the mask when its cell is set.
//
// Operations are conservative where they must approximate: a cap or a dilation marks every cell
// whose region comes within the radius of the marked region (tested on cell centres with each
// cell's circumradius added, so it may mark a few cells more, never fewer). Both are exact on the
// sphere: near the poles and across the +-180 degree seam.
//
// Serialisation (capture.json "mask"): {"format": "relcam.sphere_mask", "version": 1, "width",
// "height", "encoding": "rle-varint-base64", "data"}: the cells in row-major order as
// alternating run lengths, the first run of clear cells (possibly empty), each run an unsigned
// LEB128 varint, the bytes base64 (RFC 4648, padded).

#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <vector>

#include "relcam/common/error.h"
#include "relcam/common/sphere.h"

namespace relcam {

class SphereMask {
 public:
  static constexpr int kMinWidth = 4;
  static constexpr int kMaxWidth = 65536;

  /// An empty 0 x 0 mask (contains nothing; most operations need make()).
  SphereMask() = default;
  /// All clear; `width` even in [kMinWidth, kMaxWidth].
  [[nodiscard]] static Expected<SphereMask> make(int width);

  [[nodiscard]] int width() const { return width_; }
  [[nodiscard]] int height() const { return height_; }
  /// Cell size: yaw step 2 pi / W = pitch step pi / H, radians.
  [[nodiscard]] double cellAngle() const;

  [[nodiscard]] bool cell(int i, int j) const {
    return cells_[std::size_t(j) * std::size_t(width_) + std::size_t(i)] != 0;
  }
  void setCell(int i, int j, bool value = true) {
    cells_[std::size_t(j) * std::size_t(width_) + std::size_t(i)] = value ? 1 : 0;
  }
  /// The cell containing direction `d` (any non-zero vector): (column, row).
  [[nodiscard]] std::pair<int, int> cellOf(const Vec3& d) const;
  [[nodiscard]] Vec3 cellCentre(int i, int j) const;
  /// Largest angle from a cell's centre to any point of it (cells of row j), radians.
  [[nodiscard]] double cellRadius(int j) const { return radius_[std::size_t(j)]; }
  /// Solid angle of one cell of row j, steradians.
  [[nodiscard]] double cellSolidAngle(int j) const;

  void set(const Vec3& d);
  [[nodiscard]] bool test(const Vec3& d) const;
  void fill(bool value);

  /// Marks every cell that comes within `radius` (rad) of `centre` (a non-zero vector).
  void addCap(const Vec3& centre, double radius);
  /// Marks every cell that comes within `radius` (rad) of a set cell. radius >= 0.
  void dilate(double radius);
  [[nodiscard]] SphereMask dilated(double radius) const;
  /// Union with a mask of the same size.
  [[nodiscard]] Expected<void> unite(const SphereMask& other);
  /// The OR of `factor` x `factor` blocks: a W / factor mask containing this one. `factor`
  /// must divide W / 2.
  [[nodiscard]] Expected<SphereMask> coarsened(int factor) const;

  [[nodiscard]] std::size_t count() const;
  [[nodiscard]] bool none() const { return count() == 0; }
  [[nodiscard]] bool all() const { return count() == cells_.size(); }
  /// Fraction of the sphere's solid angle (4 pi) that the set cells cover, in [0, 1].
  [[nodiscard]] double coverage() const;

  [[nodiscard]] nlohmann::json toJson() const;
  /// Parses and validates toJson's form (kCorrupt on a malformed or inconsistent mask).
  [[nodiscard]] static Expected<SphereMask> fromJson(const nlohmann::json& j);

  friend bool operator==(const SphereMask& a, const SphereMask& b) {
    return a.width_ == b.width_ && a.cells_ == b.cells_;
  }

 private:
  /// Marks, in target row j, the cells within `dist` (rad) of the centres of columns [a, b] of
  /// source row `js` (through a per-row difference array `diff` of W + 1 entries per row).
  void markSpan(std::vector<std::int32_t>& diff, int js, int a, int b, int j, double dist) const;
  void applyDiff(const std::vector<std::int32_t>& diff);
  [[nodiscard]] double rowPitch(int j) const;  ///< centre pitch of row j
  [[nodiscard]] double maxRadius() const;

  int width_ = 0, height_ = 0;
  std::vector<std::uint8_t> cells_;
  std::vector<double> radius_;
};

/// Base64 (RFC 4648, padded) of bytes, and back (nullopt-like error on invalid input).
[[nodiscard]] std::string base64Encode(const std::vector<std::uint8_t>& bytes);
[[nodiscard]] Expected<std::vector<std::uint8_t>> base64Decode(std::string_view text);

}  // namespace relcam
