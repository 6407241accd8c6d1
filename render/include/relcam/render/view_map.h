#pragma once
// From a viewing direction to the panorama direction it sees (design.md, "physics-to-render
// contract"): view direction -> [boost of the observer] -> metric frame -> (theta, phi)
// -> aberration map -> (theta_src, phi + delta_phi) -> world.
//
// Two evaluators share that chain: the exact one (the map itself, per sample: the CPU reference
// renderer) and the GPU table (what the shaders read, mirrored here on the CPU for tests).
//
// The GPU table is indexed by c = cos theta_obs = n . a, so the shader needs no trigonometry:
// with t = n - c a (length sin theta_obs) it stores, per texel,
//   A = cos theta_src,  P = B cos delta_phi,  Q = B sin delta_phi,  ln(freq_ratio),
// B = sin theta_src / sin theta_obs, and the source direction is s = A a + P t + Q (a x t),
// normalised. The functions are smooth in c at both poles (B -> the zenith slope). Each status
// segment of the aberration table becomes uniform runs of texels (see GpuCoord), sized by
// doubling until linear interpolation meets the budget; no run crosses an edge.

#include <functional>
#include <optional>
#include <span>
#include <vector>

#include "relcam/common/error.h"
#include "relcam/common/sphere.h"
#include "relcam/physics/aberration.h"
#include "relcam/physics/lut.h"

namespace relcam::render {

/// The metric's axis a in the world, with e1 perpendicular to it and e2 = a x e1.
struct MetricFrame {
  Vec3 a = Vec3::UnitX(), e1 = -Vec3::UnitY(), e2 = Vec3::UnitZ();
  /// a = directionFromYawPitch(yaw, pitch); e1 the world's up (+z) made perpendicular to a
  /// (+x when a is vertical).
  [[nodiscard]] static MetricFrame fromAxis(double yaw, double pitch);
};

/// A boost of the observer relative to the map's reference observer (physics.md section 5):
/// speed beta < 1 along the world direction `direction`.
struct Boost {
  double beta = 0.0;
  Vec3 direction = Vec3::UnitX();
};

/// Reference-frame direction and Doppler factor 1/(gamma (1 - beta . n')) of the boosted
/// observer's viewing direction n' (world, unit). Stable for gamma >> 1 (uses 1 - beta via the
/// rapidity, never 1 - beta^2).
struct BoostedDirection {
  Vec3 n;
  double doppler = 1.0;
};
[[nodiscard]] BoostedDirection applyBoost(const Vec3& n_prime, const Boost& boost);

/// What a viewing direction sees.
struct SourceSample {
  Vec3 direction = Vec3::Zero();  ///< world, unit; zero unless escaped
  double freq_ratio = 0.0;        ///< nu_obs / nu_src (boost included)
  physics::RayStatus status = physics::RayStatus::kTrapped;
  [[nodiscard]] bool escaped() const { return status == physics::RayStatus::kEscaped; }
};

/// The observer: metric, the axis orientation in the scene and an optional boost.
struct ViewSpec {
  physics::MetricParams metric;
  double axis_yaw = 0.0, axis_pitch = 0.0;  ///< radians
  std::optional<Boost> boost;
};

/// Source direction from a map value (physics.md section 0) for metric-frame view direction n.
[[nodiscard]] Vec3 sourceFromPolar(const MetricFrame& f, const Vec3& n, double theta_src,
                                   double delta_phi);

using PolarMap = std::function<physics::RayResult(double theta_obs)>;

/// The exact chain around any polar map.
class ExactView {
 public:
  ExactView(const ViewSpec& spec, PolarMap map);
  [[nodiscard]] SourceSample operator()(const Vec3& view_world) const;
  [[nodiscard]] const MetricFrame& frame() const { return frame_; }

 private:
  ViewSpec spec_;
  MetricFrame frame_;
  PolarMap map_;
};

/// How a run of texels is indexed. Near the poles uniform steps in c would be steps of
/// sqrt(2 dc) in theta, so runs in each hemisphere use u = sqrt(1 -+ c) (nearly uniform in
/// theta, and free of trigonometry); a run that ends at a logarithmic edge uses -ln(c - c_edge).
enum class GpuCoord : int { kNorth = 0, kSouth = 1, kLogEdge = 2 };

struct GpuSegment {
  double c_lo = -1.0, c_hi = 1.0;  ///< cos theta_obs range
  double c_edge = 0.0;             ///< kLogEdge: the edge (= c_lo)
  /// kLogEdge: the edge's distance from its nearer pole, 1 + c_edge (south) or 1 - c_edge;
  /// the shader forms c - c_edge from it and a cancellation-free 1 -+ c.
  double edge_pole_distance = 0.0;
  GpuCoord coord = GpuCoord::kNorth;
  physics::RayStatus status = physics::RayStatus::kEscaped;
  double coord0 = 0.0, inv_step = 0.0;  ///< texel i sits at coordinate coord0 + i / inv_step
  int first = 0, count = 0;             ///< texels of an escaped segment
};

/// The coordinate in a run of a direction with c = n . a, omc = 1 - c and opc = 1 + c (the
/// latter two computed as |n -+ a|^2 / 2, free of cancellation at the poles).
[[nodiscard]] double gpuCoordinate(const GpuSegment& s, double omc, double opc);
/// c - c_edge of a kLogEdge run, from the pole distances.
[[nodiscard]] double gpuEdgeDistance(const GpuSegment& s, double omc, double opc);

struct GpuTable {
  /// Closed form instead of texels (flat space seen by a boosted observer, physics.md section 1):
  /// A = (c - beta)/(1 - beta c), B = ratio = 1/(gamma (1 - beta c)).
  std::optional<double> sr_beta;
  std::vector<GpuSegment> segments;
  std::vector<float> texels;   ///< RGBA per texel: A, P, Q, ln ratio
  double budget_rad = 0.0;     ///< requested direction error
  double max_error_rad = 0.0;  ///< achieved (viewing angle) at the check points
  double max_log_ratio_error = 0.0;
  [[nodiscard]] int texelCount() const { return int(texels.size() / 4); }
};

inline constexpr int kMaxGpuSegments = 16;
inline constexpr int kMaxGpuTexels = 1 << 20;

/// Resamples an aberration table for the GPU to within `budget_rad` and physics::kRatioBudget
/// (ln ratio), measured against the table at three points per interval. The direction error is
/// measured as a viewing angle: source error / the map's smallest stretch (floored at 0.1).
[[nodiscard]] Expected<GpuTable> buildGpuTable(const physics::AberrationTable& table,
                                               double budget_rad);
/// The same with at least `min_counts[k]` texels in escaped run k (in order): a layout shared
/// with other tables, so that they can be mixed texel by texel. Empty: as above.
[[nodiscard]] Expected<GpuTable> buildGpuTable(const physics::AberrationTable& table,
                                               double budget_rad, std::span<const int> min_counts);
/// The closed-form table of special relativity (no texels).
[[nodiscard]] GpuTable specialRelativityGpuTable(double beta);

/// Texel counts of the escaped runs, in order.
[[nodiscard]] std::vector<int> gpuRunCounts(const GpuTable& t);
/// Whether two tables have the same runs (statuses, coordinates, sides of the equator) and so
/// can be matched run by run; `counts_too`: with the same texel counts (mixGpuTables needs it).
[[nodiscard]] bool sameGpuLayout(const GpuTable& a, const GpuTable& b, bool counts_too = true);
/// (1 - w) a + w b: texels, run ranges, edges and steps, run by run (sameGpuLayout(a, b)).
[[nodiscard]] GpuTable mixGpuTables(const GpuTable& a, const GpuTable& b, double w);

/// How far a GPU table is from an aberration table, read as the shader reads it.
struct GpuTableError {
  double direction_rad = 0.0;  ///< largest viewing-angle error (as buildGpuTable measures it)
  double log_ratio = 0.0;      ///< largest |error| of ln ratio
  double edge_rad = 0.0;       ///< largest distance between matching status edges (inf: none)
};
/// Measured at three points a texel interval of every escaped run (where both tables say the
/// ray escapes) and at every status edge.
[[nodiscard]] GpuTableError measureGpuTable(const GpuTable& t,
                                            const physics::AberrationTable& table);

/// The lookup exactly as the shader does it (float texels, double arithmetic).
struct GpuLookup {
  bool escaped = false;
  double A = 1, P = 0, Q = 0, log_ratio = 0;
  double dA = 0, dP = 0, dQ = 0;  ///< derivatives with respect to c
};
[[nodiscard]] GpuLookup lookupGpuTable(const GpuTable& t, double c, double omc, double opc);
[[nodiscard]] inline GpuLookup lookupGpuTable(const GpuTable& t, double c) {
  return lookupGpuTable(t, c, 1.0 - c, 1.0 + c);
}

/// The chain through the GPU table (a CPU mirror of the shader).
[[nodiscard]] SourceSample evalGpuTable(const GpuTable& t, const ViewSpec& spec,
                                        const MetricFrame& f, const Vec3& view_world);

}  // namespace relcam::render
