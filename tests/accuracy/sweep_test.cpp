// Dense sweep: every ray of every metric and parameter set ends in bounded work with a valid
// status, and an escaped ray never carries NaN. RELCAM_SWEEP_RAYS sets the rays per case
// (10^5 under the "slow" label, fewer in the default run).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <numbers>

#include "relcam/physics/aberration.h"

namespace relcam::physics {
namespace {

int raysPerCase() {
  const char* s = std::getenv("RELCAM_SWEEP_RAYS");
  return s != nullptr ? std::max(10, std::atoi(s)) : 2000;
}

class Sweep : public ::testing::TestWithParam<std::tuple<MetricParams, MapMethod>> {};

TEST_P(Sweep, BoundedAndFinite) {
  const auto& [p, method] = GetParam();
  auto m = makeAberrationMap(p, method);
  ASSERT_TRUE(m) << m.error().message;
  const int n = raysPerCase();
  int escaped = 0;
  std::uint64_t max_evals = 0;
  for (int i = 0; i < n; ++i) {
    const double th = std::numbers::pi * i / (n - 1);
    const RayResult r = (*m)->eval(th);
    ASSERT_LE(static_cast<int>(r.status), 2);
    max_evals = std::max<std::uint64_t>(max_evals, r.rhs_evals);
    if (r.escaped()) {
      ++escaped;
      ASSERT_TRUE(std::isfinite(r.theta_src) && std::isfinite(r.delta_phi) &&
                  std::isfinite(r.freq_ratio))
          << p.describe() << " theta_obs=" << th;
      ASSERT_GT(r.freq_ratio, 0.0);
    } else {
      ASSERT_TRUE(std::isnan(r.theta_src));
    }
  }
  EXPECT_GT(escaped, 0);
  EXPECT_LT(max_evals, 13u * 200001u);  // the step budget bounds the work
  RecordProperty("max_rhs_evals", std::to_string(max_evals));
}

INSTANTIATE_TEST_SUITE_P(
    All, Sweep,
    ::testing::Combine(
        ::testing::Values(MetricParams{MetricKind::kMinkowski, 0.9, 10, 0, 0, 8, 1},
                          MetricParams{MetricKind::kMinkowski, 1 - 1e-12, 10, 0, 0, 8, 1},
                          MetricParams{MetricKind::kSchwarzschild, 0, 2.001, 0, 0, 8, 1},
                          MetricParams{MetricKind::kSchwarzschild, 0, 3.0, 0, 0, 8, 1},
                          MetricParams{MetricKind::kSchwarzschild, 0, 10.0, 0, 0, 8, 1},
                          MetricParams{MetricKind::kSchwarzschild, 0, 1000.0, 0, 0, 8, 1},
                          MetricParams{MetricKind::kKerr, 0, 3.0, 0.998, 0, 8, 1},
                          MetricParams{MetricKind::kKerr, 0, 10.0, 0.5, 0, 8, 1},
                          MetricParams{MetricKind::kKerr, 0, 2.5, 1.0, 0, 8, 1},
                          MetricParams{MetricKind::kAlcubierre, 0, 10, 0, 0.8, 8, 1},
                          MetricParams{MetricKind::kAlcubierre, 0, 10, 0, 1.0, 8, 1},
                          MetricParams{MetricKind::kAlcubierre, 0, 10, 0, 5.0, 8, 1},
                          MetricParams{MetricKind::kAlcubierre, 0, 10, 0, 2.0, 64, 1}),
        // The default path and the general 8-variable tracer.
        ::testing::Values(MapMethod::kAuto, MapMethod::kGeodesicDopri5)),
    [](const auto& param_info) {
      std::string s = std::get<0>(param_info.param).describe() + "_" +
                      std::string(mapMethodName(std::get<1>(param_info.param)));
      for (char& c : s)
        if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
      return s;
    });

}  // namespace
}  // namespace relcam::physics
