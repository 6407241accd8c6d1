// The hard cases of physics.md section 6, each with its limiting behaviour asserted.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "relcam/physics/aberration.h"
#include "relcam/physics/alcubierre.h"
#include "relcam/physics/kerr.h"
#include "relcam/physics/minkowski.h"
#include "relcam/physics/schwarzschild.h"
#include "relcam/physics/tracer.h"

namespace relcam::physics {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;

IntegratorConfig tight(double tol = 1e-12) {
  IntegratorConfig c;
  c.rtol = c.atol = tol;
  return c;
}

TEST(HardCases, SpecialRelativityNearLightSpeed) {
  const double beta = 0.999999, D = dopplerFactor(beta);
  EXPECT_NEAR(D, 1414.2, 0.05);
  // theta_src ~ D theta_obs at the front, pi - theta_src ~ (pi - theta_obs)/D at the back.
  for (double e : {1e-9, 1e-7}) {
    EXPECT_NEAR(specialRelativityMap(e, D).theta_src / e, D, 1e-6 * D);
  }
  // At the back pi - theta_src is ~e/D: keep it well above the ulp of pi (4.4e-16).
  for (double e : {1e-6, 1e-5}) {
    EXPECT_NEAR((kPi - specialRelativityMap(kPi - e, D).theta_src) / e, 1 / D, 1e-5 / D);
    const double h = 1e-3 * e;  // slope = ratio in [1/D, D]
    const double slope = (specialRelativityMap(kPi - e + h, D).theta_src -
                          specialRelativityMap(kPi - e - h, D).theta_src) /
                         (2 * h);
    EXPECT_NEAR(slope, specialRelativityMap(kPi - e, D).freq_ratio, 1e-3 / D);
  }
  // The cone theta_obs < 0.081 deg holds the whole forward hemisphere.
  EXPECT_NEAR(specialRelativityMap(0.081 * kDeg, D).theta_src, kPi / 2, 0.002);
}

TEST(HardCases, SchwarzschildClosedFormMatches50DigitQuadrature) {
  // Source: scripts/schwarzschild_reference.py (mpmath 1.3.0, 50 digits, tanh-sinh quadrature of
  // int du/sqrt(P), split at the turning point and at u = 1/3).
  struct Ref {
    double theta, r_obs, theta_src;
  };
  const Ref refs[] = {
      {0.5, 10, 0.56051838340691751772},
      {2.0, 10, 2.4203594502234815421},
      {2.6, 10, 4.5400867611893071687},
      {1.5707963, 3, 19.152309280378563256},
      {0.5, 3, 0.88539186675056555828},
      {0.04646708860972827, 2.001, 2.7200434313042553577},
      {0.05517966772405232, 2.001, 4.3254847149347484542},
      {0.05802577690139817, 2.001, 8.3290401360440958854},
      {3.0, 1000, 3.0287802280344266248},
      {1.0, 6, 1.254546404101209975},
  };
  for (const Ref& r : refs) {
    const double tc = schwarzschildCriticalAngle(r.r_obs);
    // About ten ulp of the result (R_F and the subtraction of the Legendre terms) plus the
    // conditioning of theta_obs itself (ulp * slope).
    const double tol = 4e-15 * (1 + r.theta_src) + 2e-16 * r.theta / std::abs(tc - r.theta);
    EXPECT_NEAR(schwarzschildExactMap(r.theta, r.r_obs).theta_src, r.theta_src, tol)
        << r.theta << " " << r.r_obs;
  }
}

TEST(HardCases, SchwarzschildLogDivergenceHasUnitCoefficient) {
  for (double ro : {2.001, 2.5, 3.0, 4.0, 6.0, 10.0, 1000.0}) {
    const double tc = schwarzschildCriticalAngle(ro);
    // Distances relative to the smaller of the escape cone and the shadow: going from 1e-5 to
    // 1e-8 of it adds ln(1000) = 6.908 rad (coefficient exactly 1), and again to 1e-11.
    const double scale = std::min(tc, kPi - tc);
    const double a = schwarzschildExactMap(tc - 1e-5 * scale, ro).theta_src;
    const double b = schwarzschildExactMap(tc - 1e-8 * scale, ro).theta_src;
    EXPECT_NEAR(b - a, std::log(1000.0), 2e-4) << ro;
  }
}

TEST(HardCases, SchwarzschildTracerNearCriticalWithinFloat64Limits) {
  // physics.md: float64 ODE (rtol 1e-12) errs by 1e-10 / 1e-7 / 1e-4 rad at 1e-3 / 1e-6 / 1e-9.
  const double expect[] = {1e-9, 1e-6, 1e-3};
  const double dist[] = {1e-3, 1e-6, 1e-9};
  for (double ro : {4.0, 10.0}) {
    Schwarzschild st(ro, 1e-12);
    const double tc = schwarzschildCriticalAngle(ro);
    for (int i = 0; i < 3; ++i) {
      const double th = tc * (1 - dist[i]);
      const RayResult ode = traceRay(st, th, tight());
      ASSERT_TRUE(ode.escaped());
      EXPECT_NEAR(ode.theta_src, schwarzschildExactMap(th, ro).theta_src, expect[i]) << ro;
    }
  }
}

TEST(HardCases, SchwarzschildNearHorizonObserver) {
  const double ro = 2.001;
  EXPECT_NEAR(schwarzschildCriticalAngle(ro), 0.0581, 1e-4);
  const RayResult z = schwarzschildExactMap(0.0, ro);
  EXPECT_NEAR(z.freq_ratio, 44.73, 0.01);
  const double h = 1e-7;
  EXPECT_NEAR(schwarzschildExactMap(h, ro).theta_src / h, 44.73, 0.01);  // zenith slope
  // The whole sky fits in a cap of 3.33 deg across.
  EXPECT_NEAR(2 * schwarzschildCriticalAngle(ro) / kDeg, 6.66, 0.01);
}

TEST(HardCases, SchwarzschildPhotonSphereObserver) {
  EXPECT_EQ(schwarzschildCriticalAngle(3.0), kPi / 2);
  EXPECT_FALSE(schwarzschildExactMap(kPi / 2, 3.0).escaped());  // on the unstable orbit
  EXPECT_TRUE(schwarzschildExactMap(std::nextafter(kPi / 2, 0.0), 3.0).escaped());
}

TEST(HardCases, SchwarzschildFarObserverTail) {
  Schwarzschild st(1000.0, 1e-12);
  for (double th : {0.5, 2.0, 3.0, 3.13}) {
    const RayResult a = traceRay(st, th, tight());
    const RayResult b = schwarzschildExactMap(th, 1000.0);
    ASSERT_TRUE(a.escaped());
    EXPECT_NEAR(a.theta_src, b.theta_src, 1e-9 + 1e-12 / (schwarzschildCriticalAngle(1000) - th));
  }
}

TEST(HardCases, SchwarzschildMonotone) {
  for (double ro : {2.001, 3.0, 10.0}) {
    const double tc = schwarzschildCriticalAngle(ro);
    double prev = -1;
    for (int i = 0; i < 20000; ++i) {
      const double th = tc * (i / 20000.0);
      const double v = schwarzschildExactMap(th, ro).theta_src;
      ASSERT_GT(v, prev) << ro << " " << th;
      prev = v;
    }
  }
}

TEST(HardCases, KerrNearCriticalDiverges) {
  KerrAxis k(0.998, 3.0, 1e-12);
  const double tc = kerrCriticalAngle(0.998, 3.0);
  const RayResult r = traceRay(k, tc * (1 - 1e-9), tight());
  ASSERT_TRUE(r.escaped());
  EXPECT_NEAR(r.theta_src, 27.5, 0.05);  // physics.md [num]
  EXPECT_NEAR(r.delta_phi, -12.3, 0.05);
  // The closed form agrees within the float64 ODE's error there (~1e-4, physics.md).
  const RayResult q = KerrQuadrature(0.998, 3.0).eval(tc * (1 - 1e-9));
  ASSERT_TRUE(q.escaped());
  EXPECT_NEAR(q.theta_src, r.theta_src, 1e-3);
  EXPECT_NEAR(q.delta_phi, r.delta_phi, 1e-3);
  // Logarithmic growth: equal increments per decade of distance to theta_c.
  const RayResult a = traceRay(k, tc * (1 - 1e-3), tight());
  const RayResult b = traceRay(k, tc * (1 - 1e-5), tight());
  const RayResult c = traceRay(k, tc * (1 - 1e-7), tight());
  EXPECT_NEAR(c.theta_src - b.theta_src, b.theta_src - a.theta_src, 0.01);
  EXPECT_NEAR(c.delta_phi - b.delta_phi, b.delta_phi - a.delta_phi, 0.01);
  EXPECT_LT(c.delta_phi, b.delta_phi);
}

TEST(HardCases, KerrSmallAnglesAndTwistSign) {
  KerrAxis k(0.998, 3.0, 1e-12);
  double prev_src = -1, prev_phi = 1;
  for (double th : {1e-6, 1e-4, 1e-2, 0.1, 0.3, 0.6, 1.0}) {
    const RayResult r = traceRay(k, th, tight());
    ASSERT_TRUE(r.escaped());
    EXPECT_GT(r.theta_src, prev_src);
    EXPECT_LE(r.delta_phi, 0.0);  // images rotate with the hole
    EXPECT_LT(r.delta_phi, prev_phi + 1e-15);
    prev_src = r.theta_src;
    prev_phi = r.delta_phi;
  }
  EXPECT_NEAR(traceRay(k, 1e-6, tight()).delta_phi, 0.0, 1e-9);  // dphi -> 0 in the KS frame
  // Spin reversal mirrors the twist.
  KerrAxis m(-0.998, 3.0, 1e-12);
  const RayResult p = traceRay(k, 0.8, tight()), q = traceRay(m, 0.8, tight());
  EXPECT_NEAR(p.theta_src, q.theta_src, 1e-9);
  EXPECT_NEAR(p.delta_phi, -q.delta_phi, 1e-9);
  EXPECT_NEAR(p.freq_ratio, std::sqrt((9 + 0.998 * 0.998) / (9 - 6 + 0.998 * 0.998)), 1e-12);
}

TEST(HardCases, WarpBlindConeAndTrapping) {
  const double v = 2.0;
  Alcubierre w(v, 8.0, 1.0, 1e-12);
  const double edge = std::acos(-1 / v);  // 120 deg
  double max_src = 0;
  for (double deg = 100; deg < 180; deg += 0.5) {
    const RayResult r = traceRay(w, deg * kDeg, tight());
    if (!r.escaped()) continue;
    max_src = std::max(max_src, r.theta_src);
    EXPECT_GT(r.freq_ratio, 0.0);
  }
  EXPECT_LT(max_src, edge);
  EXPECT_GT(max_src, edge - 0.01);  // theta_src -> arccos(-1/v) from below
  // Ratio below 1e-3 from about 155.5 deg, below 1e-12 (trapped) from about 177.7 deg.
  EXPECT_GT(traceRay(w, 153 * kDeg, tight()).freq_ratio, 1e-3);
  EXPECT_LT(traceRay(w, 158 * kDeg, tight()).freq_ratio, 1e-3);
  EXPECT_EQ(traceRay(w, 179.5 * kDeg, tight()).status, RayStatus::kTrapped);
  EXPECT_EQ(traceRay(w, kPi, tight()).status, RayStatus::kTrapped);
}

TEST(HardCases, WarpSharpWallsConvergeToTheThinWallLimit) {
  // v = 0.5, theta = 60 deg: offsets 0.075, 0.019, 0.0048, 0.0012 deg at sigma R = 32 .. 2048.
  const double expect[] = {0.075, 0.019, 0.0048, 0.0012};
  const double sr[] = {32, 128, 512, 2048};
  for (int i = 0; i < 4; ++i) {
    Alcubierre w(0.5, sr[i], 1.0, 1e-12);
    const RayResult r = traceRay(w, 60 * kDeg, tight());
    ASSERT_TRUE(r.escaped());
    const double off = (r.theta_src - 60 * kDeg) / kDeg;
    EXPECT_NEAR(std::abs(off), expect[i], 0.1 * expect[i]) << sr[i];
    EXPECT_NEAR(r.freq_ratio, 1 + 0.5 * std::cos(r.theta_src), 1e-9);
  }
}

TEST(HardCases, WarpMarginalSpeedAtTheRear) {
  Alcubierre w(1.0, 8.0, 1.0, 1e-12);
  const RayResult r = traceRay(w, kPi, tight());
  // theta_obs = pi in double is 1.2e-16 off the axis, and v = 1 amplifies that (ill-conditioned):
  // assert only what is stable: a near-black rear ray, or a trapped one.
  if (r.escaped()) {
    EXPECT_NEAR(r.theta_src, kPi, 0.05);
    EXPECT_LT(r.freq_ratio, 1e-3);
  } else {
    EXPECT_EQ(r.status, RayStatus::kTrapped);
  }
  const RayResult s = traceRay(w, kPi - 1e-3, tight());
  EXPECT_TRUE(!s.escaped() || std::isfinite(s.theta_src));
}

TEST(HardCases, EveryEscapingDomainIsMonotone) {
  const MetricParams cases[] = {
      {MetricKind::kKerr, 0, 3.0, 0.998, 0, 8, 1},
      {MetricKind::kAlcubierre, 0, 10, 0, 0.8, 8, 1},
      {MetricKind::kAlcubierre, 0, 10, 0, 5.0, 8, 1},
  };
  for (const MetricParams& p : cases) {
    auto m = makeAberrationMap(p);
    ASSERT_TRUE(m);
    double prev = -1;
    for (int i = 0; i <= 600; ++i) {
      const RayResult r = (*m)->eval(kPi * i / 600.0);
      if (!r.escaped()) break;
      // Strictly increasing while the ray is visible; where the warp map goes flat toward the
      // trapped cone (ratio < 1e-6) neighbours may be equal in double precision.
      if (r.freq_ratio > 1e-6) {
        EXPECT_GT(r.theta_src, prev) << p.describe() << " i=" << i;
      } else {
        EXPECT_GE(r.theta_src, prev - 1e-9) << p.describe() << " i=" << i;
      }
      prev = r.theta_src;
    }
  }
}

}  // namespace
}  // namespace relcam::physics
