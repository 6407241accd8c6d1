// Table sweeps (render/tables.h): a sequence that varies one metric parameter is served by mixes
// of a few tables where they meet the budget, and by one table a value where they cannot.

#include "relcam/render/tables.h"

#include <gtest/gtest.h>

#include <cmath>

#include "relcam/physics/lut.h"
#include "relcam/render/pipeline.h"

namespace relcam::render {
namespace {

using physics::MapMethod;
using physics::MetricParams;

/// 0.05 px of a 320-wide frame 90 deg across (the CPU tests' frames).
const double kBudget = physics::pixelBudgetToRadians(0.05, 90.0, 320);

std::vector<double> ramp(double a, double b, int n) {
  std::vector<double> v;
  for (int i = 0; i < n; ++i) v.push_back(a + (b - a) * i / (n - 1));
  return v;
}

/// A near-exact table of `p` (a hundredth of the budget) to measure a GPU table against.
physics::AberrationTable reference(const MetricParams& p) {
  auto map = physics::makeAberrationMap(p, MapMethod::kAuto, 1e-12);
  physics::LutBuildOptions o;
  o.budget_rad = kBudget / 100.0;
  auto t = physics::AberrationTable::build(**map, o);
  EXPECT_TRUE(t) << t.error().describe();
  return std::move(*t);
}

TEST(TableMix, EndsAreTheTablesThemselves) {
  auto a = makeGpuTable(MetricParams::alcubierre(0.5), MapMethod::kAuto, kBudget);
  auto tb = makeAberrationTable(MetricParams::alcubierre(0.52), MapMethod::kAuto, kBudget, {});
  ASSERT_TRUE(a && tb);
  auto b = buildGpuTable(*tb, kBudget / 2.0, gpuRunCounts(*a));
  ASSERT_TRUE(b);
  ASSERT_TRUE(sameGpuLayout(*a, *b)) << a->texelCount() << " vs " << b->texelCount();
  EXPECT_EQ(mixGpuTables(*a, *b, 0.0).texels, a->texels);
  EXPECT_EQ(mixGpuTables(*a, *b, 1.0).texels, b->texels);
  // A table raised to more texels than it needs still meets its budget.
  const std::vector<int> more(gpuRunCounts(*a).size(), 2 * gpuRunCounts(*a)[0] - 1);
  auto finer = buildGpuTable(*tb, kBudget / 2.0, more);
  ASSERT_TRUE(finer);
  EXPECT_EQ(gpuRunCounts(*finer), more);
  EXPECT_LE(measureGpuTable(*finer, *tb).direction_rad, kBudget / 2.0);
}

TEST(TableSweep, MixesServeEveryValueWithinTheBudget) {
  // A slow warp ramp, 150 frames: neighbouring tables differ little and mixes of two serve most.
  const std::vector<double> v = ramp(0.3, 0.6, 150);
  auto sweep =
      TableSweep::build(MetricParams::alcubierre(0.3), "v", v, MapMethod::kAuto, kBudget, {});
  ASSERT_TRUE(sweep) << sweep.error().describe();
  const SweepReport& r = sweep->report();
  EXPECT_EQ(r.choice, "interpolated");
  EXPECT_EQ(r.distinct, 150);
  EXPECT_EQ(r.built + r.interpolated, 150);
  EXPECT_LT(r.built, 150 / 2) << r.describe();  // 57 here
  EXPECT_LE(r.worst_check_rad, kBudget / 2.0);
  // Every fifth value, checked or not, against a near-exact table: within the budget that one
  // table a frame meets (half for its table, half for the resample), ln ratio within twice the
  // ratio budget (the same split).
  int mixed = 0;
  for (std::size_t i = 0; i < v.size(); i += 5) {
    const MetricParams p = MetricParams::alcubierre(v[i]);
    TableReport tr;
    auto t = sweep->at(p, MapMethod::kAuto, kBudget, &tr);
    ASSERT_TRUE(t) << v[i];
    mixed += tr.interpolated ? 1 : 0;
    const GpuTableError e = measureGpuTable(*t, reference(p));
    EXPECT_LE(e.direction_rad, kBudget) << "v = " << v[i];
    EXPECT_LE(e.log_ratio, 2.0 * physics::kRatioBudget) << "v = " << v[i];
    EXPECT_LE(e.edge_rad, kBudget) << "v = " << v[i];
  }
  EXPECT_GT(mixed, 15);
  // Nothing else is served: another value, another budget, another method.
  EXPECT_FALSE(sweep->at(MetricParams::alcubierre(0.31), MapMethod::kAuto, kBudget));
  EXPECT_FALSE(sweep->at(MetricParams::alcubierre(v[3]), MapMethod::kAuto, kBudget / 2));
  EXPECT_FALSE(sweep->at(MetricParams::alcubierre(v[3]), MapMethod::kRk4, kBudget));
  EXPECT_FALSE(sweep->at(MetricParams::alcubierre(v[3], 4.0), MapMethod::kAuto, kBudget));
  // Deterministic (the nodes build on all cores): a second plan serves the same texels.
  auto again =
      TableSweep::build(MetricParams::alcubierre(0.3), "v", v, MapMethod::kAuto, kBudget, {});
  ASSERT_TRUE(again);
  for (std::size_t i : {1u, 77u, 148u}) {
    const MetricParams p = MetricParams::alcubierre(v[i]);
    EXPECT_EQ(sweep->at(p, MapMethod::kAuto, kBudget)->texels,
              again->at(p, MapMethod::kAuto, kBudget)->texels);
  }
}

TEST(TableSweep, UnevenlySpacedValuesAreCheckedWhereTheyAre) {
  // A keyframe track that crawls, then runs: 100 values in [0.30, 0.31], 40 in (0.31, 0.6]. A
  // span checked at its middle index would be checked among the crawling values and accept a
  // wide unchecked gap among the running ones.
  std::vector<double> v = ramp(0.30, 0.31, 100);
  for (double x : ramp(0.31, 0.6, 41)) {
    if (x > 0.31) v.push_back(x);
  }
  auto sweep =
      TableSweep::build(MetricParams::alcubierre(0.3), "v", v, MapMethod::kAuto, kBudget, {});
  ASSERT_TRUE(sweep) << sweep.error().describe();
  EXPECT_GT(sweep->report().interpolated, 0) << sweep->report().describe();
  for (std::size_t i = 1; i < v.size(); i += (v[i] < 0.31 ? 9 : 1)) {
    const MetricParams p = MetricParams::alcubierre(v[i]);
    auto t = sweep->at(p, MapMethod::kAuto, kBudget);
    ASSERT_TRUE(t || !sweep->at(p, MapMethod::kAuto, kBudget)) << v[i];
    if (!t) continue;  // its own table
    const GpuTableError e = measureGpuTable(*t, reference(p));
    EXPECT_LE(e.direction_rad, kBudget) << "v = " << v[i];
    EXPECT_LE(e.log_ratio, 2.0 * physics::kRatioBudget) << "v = " << v[i];
  }
}

TEST(TableSweep, AboveLightSpeedTheTrappedConesEdgeMixesToo) {
  // v = 2 -> 2.02 in 100 values: the escaped run ends at the trapped cone's edge in the log
  // coordinate, and the edge moves with v. Mixed runs are laid out over their mixed bounds (a
  // mixed start coordinate would hold the first texel over a band near the pole).
  const std::vector<double> v = ramp(2.0, 2.02, 100);
  auto sweep =
      TableSweep::build(MetricParams::alcubierre(2.0), "v", v, MapMethod::kAuto, kBudget, {});
  ASSERT_TRUE(sweep) << sweep.error().describe();
  EXPECT_EQ(sweep->report().choice, "interpolated") << sweep->report().describe();
  EXPECT_LT(sweep->report().built, 20) << sweep->report().describe();  // 9 here
  int mixed = 0;
  for (std::size_t i = 3; i < v.size(); i += 7) {
    const MetricParams p = MetricParams::alcubierre(v[i]);
    TableReport tr;
    auto t = sweep->at(p, MapMethod::kAuto, kBudget, &tr);
    ASSERT_TRUE(t) << v[i];
    mixed += tr.interpolated ? 1 : 0;
    const physics::AberrationTable ref = reference(p);
    const GpuTableError e = measureGpuTable(*t, ref);
    EXPECT_LE(e.direction_rad, kBudget) << "v = " << v[i];
    EXPECT_LE(e.log_ratio, 2.0 * physics::kRatioBudget) << "v = " << v[i];
    EXPECT_LE(e.edge_rad, kBudget) << "v = " << v[i];
    // Every direction the shader can ask for, from the pole to the edge, in steps of 1e-3 rad.
    for (double th = 0.0; th < ref.segments()[0].end; th += 1e-3) {
      const GpuLookup g = lookupGpuTable(*t, std::cos(th));
      ASSERT_TRUE(g.escaped) << th;
      EXPECT_NEAR(g.A, std::cos(ref.eval(th).theta_src), 2.0 * kBudget)
          << "v " << v[i] << " th " << th;
    }
  }
  EXPECT_GE(mixed, 10);
}

TEST(TableSweep, ABlackHoleRampGetsOneTableAValue) {
  // The shadow edge moves with r_obs, and near it the source direction winds without end: no
  // mix of two tables meets a 0.05 px budget at any spacing a movie has. The sweep finds so
  // from one mix and builds nothing more; each value's own table is makeGpuTable's.
  const std::vector<double> r = ramp(20.0, 6.0, 40);
  auto sweep =
      TableSweep::build(MetricParams::schwarzschild(20), "r_obs", r, MapMethod::kAuto, kBudget, {});
  ASSERT_TRUE(sweep) << sweep.error().describe();
  const SweepReport& rep = sweep->report();
  EXPECT_EQ(rep.choice, "per-frame") << rep.describe();
  EXPECT_EQ(rep.interpolated, 0);
  EXPECT_LE(rep.built, 3);
  EXPECT_LE(rep.checks, 1);
  EXPECT_FALSE(sweep->at(MetricParams::schwarzschild(r[5]), MapMethod::kAuto, kBudget))
      << "not a node: the frame builds its own";
  auto node = sweep->at(MetricParams::schwarzschild(r[0]), MapMethod::kAuto, kBudget);
  auto own = makeGpuTable(MetricParams::schwarzschild(r[0]), MapMethod::kAuto, kBudget);
  ASSERT_TRUE(node && own);
  EXPECT_EQ(node->texels, own->texels);
}

TEST(SequenceTables, ChoosesBetweenOneTableASetAndASweep) {
  auto key = [](const MetricParams& p, double budget = kBudget) {
    return SequenceFrameKey{p, MapMethod::kAuto, budget};
  };
  auto plan = [](const std::vector<SequenceFrameKey>& k) {
    auto p = planSequenceTables(k, {});
    EXPECT_TRUE(p) << p.error().describe();
    return std::move(*p);
  };
  const MetricParams w = MetricParams::alcubierre(0.5);
  EXPECT_EQ(plan({key(w), key(w), key(w)}).report.choice, "single");
  EXPECT_EQ(
      plan({key(MetricParams::minkowski(0.1)), key(MetricParams::minkowski(0.5))}).report.choice,
      "closed form");
  // Two parameters at once, or the budget changing (a keyframed field of view): one each.
  const auto two =
      plan({key(MetricParams::alcubierre(0.5, 8)), key(MetricParams::alcubierre(0.6, 6)),
            key(MetricParams::alcubierre(0.7, 4))});
  EXPECT_EQ(two.report.choice, "per-frame");
  EXPECT_FALSE(two.sweep);
  EXPECT_NE(two.report.reason.find("2 metric parameters"), std::string::npos) << two.report.reason;
  const auto budgets = plan({key(w, kBudget), key(MetricParams::alcubierre(0.6), kBudget * 2),
                             key(MetricParams::alcubierre(0.7), kBudget * 3)});
  EXPECT_EQ(budgets.report.choice, "per-frame");
  EXPECT_FALSE(budgets.sweep);
  // One parameter: a sweep over it.
  std::vector<SequenceFrameKey> ramped;
  for (double v : ramp(0.3, 0.6, 60)) ramped.push_back(key(MetricParams::alcubierre(v)));
  const auto swept = plan(ramped);
  ASSERT_TRUE(swept.sweep);
  EXPECT_EQ(swept.report.parameter, "v");
  EXPECT_EQ(swept.report.choice, "interpolated") << swept.report.describe();
}

}  // namespace
}  // namespace relcam::render
