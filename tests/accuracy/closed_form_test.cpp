// Closed forms against the general tracer and against their own analytic limits.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "relcam/physics/alcubierre.h"
#include "relcam/physics/kerr.h"
#include "relcam/physics/minkowski.h"
#include "relcam/physics/schwarzschild.h"
#include "relcam/physics/tracer.h"

namespace relcam::physics {
namespace {

constexpr double kPi = std::numbers::pi;

IntegratorConfig tight(IntegratorKind k = IntegratorKind::kRkf78, double tol = 1e-12) {
  IntegratorConfig c;
  c.kind = k;
  c.rtol = c.atol = tol;
  return c;
}

/// Tolerance for a double-precision code near a critical angle (the rule).
double slopeTol(double slope) { return 1e-9 + 1e-13 * std::abs(slope); }

TEST(SpecialRelativity, MatchesTextbookFormulaAndTracer) {
  for (double beta : {-0.6, 0.0, 0.3, 0.8, 0.99}) {
    const double D = dopplerFactor(beta);
    BoostedMinkowski st(beta);
    for (double th = 0.0; th <= kPi; th += 0.05) {
      const RayResult r = specialRelativityMap(th, D);
      const double textbook = std::acos((std::cos(th) - beta) / (1 - beta * std::cos(th)));
      EXPECT_NEAR(r.theta_src, textbook, 1e-7 * (1 + 1 / std::sqrt(std::max(1e-30, std::sin(th)))));
      const double gamma = 1 / std::sqrt(1 - beta * beta);
      EXPECT_NEAR(r.freq_ratio, 1 / (gamma * (1 - beta * std::cos(th))), 1e-13 * r.freq_ratio);
      const RayResult t = traceRay(st, th, tight());
      ASSERT_TRUE(t.escaped());
      EXPECT_NEAR(t.theta_src, r.theta_src, 1e-13);
      EXPECT_NEAR(t.freq_ratio, r.freq_ratio, 1e-13 * r.freq_ratio);
    }
  }
}

TEST(SpecialRelativity, ExtremeBetaNearPoles) {
  const double beta = 1.0 - 1e-12;
  const double D = dopplerFactor(beta);
  EXPECT_NEAR(D, std::sqrt(2.0 / 1e-12), 1e-3 * D);
  for (double eps : {1e-8, 1e-10, 1e-12}) {
    const RayResult f = specialRelativityMap(eps, D);
    // theta_src ~ 2 atan(D eps / 2) near 0.
    EXPECT_NEAR(f.theta_src, 2 * std::atan(D * eps / 2), 1e-15 * (1 + f.theta_src));
    const RayResult b = specialRelativityMap(kPi - eps, D);
    EXPECT_NEAR(kPi - b.theta_src, 2 * std::atan(std::tan(eps / 2) / D), 1e-15);
    EXPECT_GE(f.freq_ratio, 1 / D * (1 - 1e-15));
    EXPECT_LE(f.freq_ratio, D * (1 + 1e-15));
    EXPECT_TRUE(std::isfinite(b.freq_ratio));
  }
  EXPECT_NEAR(specialRelativityMap(0.0, D).freq_ratio, D, 1e-15 * D);
  EXPECT_NEAR(specialRelativityMap(kPi, D).freq_ratio, 1 / D, 1e-15 / D);
}

TEST(SpecialRelativity, ConformalIdentitySlopeEqualsRatio) {
  for (double beta : {0.5, 0.999999}) {
    const double D = dopplerFactor(beta);
    for (double th : {0.001, 0.3, 1.0, 2.0, 3.1}) {
      const double h = 1e-5 * std::min(th, kPi - th);
      const double slope =
          (specialRelativityMap(th + h, D).theta_src - specialRelativityMap(th - h, D).theta_src) /
          (2 * h);
      const double ratio = specialRelativityMap(th, D).freq_ratio;
      EXPECT_NEAR(slope, ratio, 1e-5 * ratio) << beta << " " << th;
      // And sin(theta_src)/sin(theta_obs) = ratio.
      EXPECT_NEAR(std::sin(specialRelativityMap(th, D).theta_src) / std::sin(th), ratio,
                  1e-9 * ratio);
    }
  }
}

TEST(Schwarzschild, ClosedFormMatchesTracer) {
  for (double ro : {2.001, 2.5, 3.0, 4.0, 6.0, 10.0, 1000.0}) {
    Schwarzschild st(ro, 1e-12);
    const double tc = schwarzschildCriticalAngle(ro);
    for (double frac : {0.0, 0.05, 0.2, 0.4, 0.6, 0.8, 0.95, 0.999}) {
      const double th = frac * tc;
      const RayResult a = schwarzschildExactMap(th, ro);
      const RayResult b = traceRay(st, th, tight());
      ASSERT_TRUE(a.escaped() && b.escaped()) << ro << " " << th;
      const double slope = 1.0 / (tc - th);
      // Next to the horizon (r_o = 2.001) the coordinate ODE is ~100x less accurate than the
      // closed form (which matches 50-digit quadrature there).
      const double tol = ro < 2.01 ? 2e-8 + 1e-9 * slope : 1e-9 + 1e-11 * slope;
      EXPECT_NEAR(a.theta_src, b.theta_src, tol) << ro << " " << th;
      EXPECT_NEAR(a.freq_ratio, std::sqrt(ro / (ro - 2)), 1e-14 * a.freq_ratio);
    }
    EXPECT_FALSE(schwarzschildExactMap(std::nextafter(tc, 4.0), ro).escaped());
  }
}

TEST(Schwarzschild, CriticalAngleExactValues) {
  EXPECT_NEAR(schwarzschildCriticalAngle(3.0), kPi / 2, 1e-15);
  EXPECT_NEAR(schwarzschildCriticalAngle(6.0), 3 * kPi / 4, 1e-15);
  EXPECT_NEAR(schwarzschildCriticalAngle(2.001), 0.0581, 5e-5);
  EXPECT_NEAR(schwarzschildCriticalAngle(1000.0), 3.13640, 5e-6);
}

TEST(Kerr, ZeroSpinEqualsSchwarzschild) {
  for (double ro : {3.5, 10.0}) {
    KerrAxis k(0.0, ro, 1e-12);
    const double tc = schwarzschildCriticalAngle(ro);
    for (double frac : {0.1, 0.5, 0.9, 0.99}) {
      const double th = frac * tc;
      const RayResult a = schwarzschildExactMap(th, ro);
      const RayResult b = traceRay(k, th, tight());
      ASSERT_TRUE(b.escaped());
      EXPECT_NEAR(b.theta_src, a.theta_src, slopeTol(1 / (tc - th)) + 1e-10);
      EXPECT_NEAR(b.delta_phi, 0.0, 1e-12);
      EXPECT_NEAR(b.freq_ratio, a.freq_ratio, 1e-13);
    }
  }
}

TEST(Kerr, MinoPathMatchesKerrSchildTracer) {
  // Two independent formulations: Mino time in u = 1/r (reduced) and Cartesian Kerr-Schild.
  for (double a : {0.5, 0.998, -0.9}) {
    KerrAxis ks(a, 3.0, 1e-12);
    KerrMino mino(a, 3.0);
    const double tc = kerrCriticalAngle(a, 3.0);
    for (double frac : {0.0, 0.05, 0.3, 0.7, 0.95, 0.999}) {
      const double th = frac * tc;
      const RayResult p = traceRay(ks, th, tight());
      const RayResult q = mino.eval(th, tight(IntegratorKind::kDopri5, 1e-13));
      ASSERT_TRUE(p.escaped() && q.escaped()) << a << " " << th;
      const double tol = 1e-10 + 1e-11 / (tc - th);
      EXPECT_NEAR(p.theta_src, q.theta_src, tol) << a << " " << th;
      EXPECT_NEAR(p.delta_phi, q.delta_phi, tol) << a << " " << th;
      EXPECT_DOUBLE_EQ(p.freq_ratio, q.freq_ratio);
      EXPECT_LT(q.hamiltonian_drift, 1e-10);
    }
    EXPECT_EQ(mino.eval(std::nextafter(tc, 4.0) + 1e-9, tight()).status, RayStatus::kCaptured);
  }
  // a = 0: the Mino path is exactly the Schwarzschild problem.
  KerrMino m0(0.0, 10.0);
  for (double th : {0.2, 1.0, 2.0, 2.6}) {
    EXPECT_NEAR(m0.eval(th, tight(IntegratorKind::kDopri5, 1e-13)).theta_src,
                schwarzschildExactMap(th, 10.0).theta_src, 1e-11);
  }
}

TEST(Kerr, ClosedFormMatchesBothTracers) {
  for (double a : {0.3, 0.998, -0.998, 1.0}) {
    for (double ro : {2.2, 3.0, 10.0}) {
      if (ro <= kerrOuterHorizon(a)) continue;
      KerrQuadrature q(a, ro);
      KerrMino mino(a, ro);
      KerrAxis ks(a, ro, 1e-12);
      const double tc = kerrCriticalAngle(a, ro);
      for (double frac : {0.0, 1e-6, 0.2, 0.5, 0.8, 0.95, 0.99, 0.999}) {
        const double th = frac * tc;
        const RayResult c = q.eval(th);
        const RayResult m = mino.eval(th, tight(IntegratorKind::kDopri5, 1e-14));
        ASSERT_TRUE(c.escaped() && m.escaped()) << a << " " << ro << " " << th;
        const double slope = 1.0 / (tc - th);
        EXPECT_NEAR(c.theta_src, m.theta_src, 1e-11 + 1e-14 * slope) << a << " " << ro << " " << th;
        EXPECT_NEAR(c.delta_phi, m.delta_phi, 1e-11 + 1e-14 * slope) << a << " " << ro << " " << th;
        if (frac == 0.5) {
          const RayResult k = traceRay(ks, th, tight());
          EXPECT_NEAR(c.theta_src, k.theta_src, 1e-10);
          EXPECT_NEAR(c.delta_phi, k.delta_phi, 1e-10);
        }
      }
      EXPECT_FALSE(q.eval(tc).escaped());
    }
  }
  // a = 0 is the Schwarzschild closed form (two different elliptic evaluations).
  for (double ro : {2.5, 6.0, 10.0}) {
    KerrQuadrature q(0.0, ro);
    const double tc = schwarzschildCriticalAngle(ro);
    for (double frac : {0.1, 0.5, 0.9, 0.999, 0.999999}) {
      const double th = frac * tc;
      EXPECT_NEAR(q.eval(th).theta_src, schwarzschildExactMap(th, ro).theta_src,
                  1e-12 + 1e-14 / (tc - th))
          << ro << " " << frac;
    }
  }
}

TEST(Alcubierre, PlanarPathMatchesGeneralTracer) {
  for (double v : {0.8, 2.0, 5.0}) {
    for (double sigma : {8.0, 64.0}) {
      Alcubierre g(v, sigma, 1.0, 1e-12);
      AlcubierrePlane p(v, sigma, 1.0, 1e-12);
      for (double th : {0.0, 0.4, 1.2, 1.9, 2.4, 2.9}) {
        // Two formulations (affine Hamiltonian, coordinate-time psi form), with Dormand-Prince
        // 5(4) and 8(5,3): Fehlberg's estimate under-reports on their quadrature components.
        const RayResult a = traceRay(g, th, tight(IntegratorKind::kDopri5, 1e-13));
        for (auto kind : {IntegratorKind::kDopri5, IntegratorKind::kDop853}) {
          const RayResult b = p.eval(th, tight(kind, 1e-13));
          ASSERT_EQ(a.status, b.status) << v << " " << sigma << " " << th;
          if (!a.escaped()) continue;
          EXPECT_NEAR(a.theta_src, b.theta_src, 2e-11)
              << v << " " << sigma << " " << th << " " << integratorName(kind);
          EXPECT_NEAR(a.freq_ratio, b.freq_ratio, 1e-10 * a.freq_ratio);
        }
      }
    }
  }
}

TEST(Alcubierre, PlanarPathDoesNotStepOverSharpWalls) {
  // physics.md's hazard: at sigma R >= 1000 an uncapped DOP853 jumped the wall and returned
  // theta_src = theta_obs. The planar path (step cap 0.5/sigma in the wall, no event landing)
  // must reproduce the thin-wall offsets of v = 0.5, 60 deg (0.075 .. 0.0012 deg) with both
  // pairs at a loose tolerance, and the general tracer to within that tolerance.
  const double expect[] = {0.075, 0.019, 0.0048, 0.0012};
  const double sr[] = {32, 128, 512, 2048};
  for (int i = 0; i < 4; ++i) {
    const Alcubierre g(0.5, sr[i], 1.0, 1e-12);
    const AlcubierrePlane p(0.5, sr[i], 1.0, 1e-8);
    const RayResult a = traceRay(g, 60 * kPi / 180, tight(IntegratorKind::kDopri5, 1e-13));
    for (auto kind : {IntegratorKind::kDopri5, IntegratorKind::kDop853}) {
      const RayResult b = p.eval(60 * kPi / 180, tight(kind, 1e-8));
      ASSERT_TRUE(b.escaped()) << sr[i];
      const double off = (b.theta_src - 60 * kPi / 180) * 180 / kPi;
      EXPECT_NEAR(std::abs(off), expect[i], 0.1 * expect[i]) << sr[i] << integratorName(kind);
      EXPECT_NEAR(b.theta_src, a.theta_src, 1e-7) << sr[i] << integratorName(kind);
    }
  }
}

TEST(Alcubierre, ManyRaysInLanesEqualOneByOne) {
  // evalMany runs the warp's rays four at a time in lock-step lanes (dopri5, dop853) or one by
  // one (rk4, rkf78); either way the results are eval's, bit for bit, over the escaped rays,
  // the horizon-hugging ones and the trapped rear (v = 2), with a count that is not a multiple
  // of the lanes.
  for (double v : {0.8, 2.0}) {
    for (auto kind : {IntegratorKind::kDop853, IntegratorKind::kDopri5, IntegratorKind::kRk4}) {
      const AlcubierrePlane p(v, 8.0, 1.0, 1e-10);
      const IntegratorConfig cfg = tight(kind, 1e-10);
      std::vector<double> th;
      for (int i = 0; i <= 202; ++i) th.push_back(kPi * i / 202);
      std::vector<RayResult> many(th.size());
      p.evalMany(th, many, cfg);
      int trapped = 0;
      for (std::size_t i = 0; i < th.size(); ++i) {
        const RayResult one = p.eval(th[i], cfg);
        ASSERT_EQ(one.status, many[i].status) << v << " " << th[i];
        trapped += !one.escaped();
        EXPECT_EQ(one.rhs_evals, many[i].rhs_evals) << v << " " << th[i];
        EXPECT_EQ(one.steps, many[i].steps);
        if (!one.escaped()) continue;
        EXPECT_EQ(one.theta_src, many[i].theta_src) << v << " " << th[i];
        EXPECT_EQ(one.freq_ratio, many[i].freq_ratio) << v << " " << th[i];
      }
      EXPECT_EQ(trapped > 0, v > 1) << v;  // only the superluminal rear is trapped
    }
  }
}

TEST(Alcubierre, ZeroSpeedIsIdentity) {
  Alcubierre w(0.0, 8.0, 1.0);
  for (double th = 0.0; th <= kPi; th += 0.1) {
    const RayResult r = traceRay(w, th, tight());
    ASSERT_TRUE(r.escaped());
    EXPECT_NEAR(r.theta_src, th, 1e-13);
    EXPECT_NEAR(r.freq_ratio, 1.0, 1e-13);
  }
}

TEST(Alcubierre, EquatorIsFixedWithUnitRatio) {
  for (double v : {0.5, 1.0, 2.0, 5.0, 10.0}) {
    for (double sigma : {2.0, 8.0, 32.0}) {
      Alcubierre w(v, sigma, 1.0);
      const RayResult r = traceRay(w, kPi / 2, tight());
      ASSERT_TRUE(r.escaped());
      EXPECT_NEAR(r.theta_src, kPi / 2, 1e-14) << v << " " << sigma;
      EXPECT_NEAR(r.freq_ratio, 1.0, 1e-14);
      // 0 maps to 0 with ratio 1 + v.
      const RayResult z = traceRay(w, 0.0, tight());
      EXPECT_NEAR(z.theta_src, 0.0, 1e-14);
      EXPECT_NEAR(z.freq_ratio, 1 + v, 1e-8 * (1 + v));
    }
  }
}

TEST(Alcubierre, RatioIsOnePlusVCosThetaSrc) {
  for (double v : {0.8, 2.0}) {
    Alcubierre w(v, 8.0, 1.0);
    for (double th : {0.4, 1.2, 2.0, 2.6}) {
      const RayResult r = traceRay(w, th, tight());
      ASSERT_TRUE(r.escaped());
      EXPECT_NEAR(r.freq_ratio, 1 + v * std::cos(r.theta_src), 1e-9 * (1 + v));
    }
  }
}

TEST(Alcubierre, ScaleInvariance) {
  // g depends only on (v, sigma R).
  for (double th : {0.5, 2.2}) {
    const RayResult a = traceRay(Alcubierre(2.0, 8.0, 1.0), th, tight());
    const RayResult b = traceRay(Alcubierre(2.0, 2.0, 4.0), th, tight());
    const RayResult c = traceRay(Alcubierre(2.0, 80.0, 0.1), th, tight());
    EXPECT_NEAR(a.theta_src, b.theta_src, 1e-10);
    EXPECT_NEAR(a.theta_src, c.theta_src, 1e-10);
  }
}

TEST(Integrators, AllThreeAgreeAndConserve) {
  Schwarzschild s(10.0, 1e-12);
  KerrAxis k(0.998, 3.0, 1e-12);
  Alcubierre w(2.0, 8.0, 1.0, 1e-12);
  const Spacetime* sts[] = {&s, &k, &w};
  for (const Spacetime* st : sts) {
    for (double th : {0.3, 1.2, 1.7}) {
      const RayResult ref = traceRay(*st, th, tight(IntegratorKind::kRkf78, 1e-13));
      for (auto kind : {IntegratorKind::kRk4, IntegratorKind::kDopri5, IntegratorKind::kRkf78}) {
        const RayResult r = traceRay(*st, th, tight(kind, 1e-11));
        ASSERT_EQ(r.status, ref.status) << st->name() << th;
        if (!r.escaped()) continue;
        EXPECT_NEAR(r.theta_src, ref.theta_src, 1e-8)
            << st->name() << " " << th << " " << integratorName(kind);
        EXPECT_NEAR(r.delta_phi, ref.delta_phi, 1e-8);
        EXPECT_LT(r.hamiltonian_drift, 1e-9);
        EXPECT_LT(r.conserved_drift, 1e-12);  // k_t is exactly conserved: dk_t/dl = 0
      }
    }
  }
}

TEST(Integrators, ForwardThenBackwardReturnsToTheObserver) {
  // Integrate the Schwarzschild ray out to r = 50, then reverse the momentum and integrate
  // back: the ray must return to the observer's radius with the opposite radial momentum.
  Schwarzschild st(10.0, 1e-12);
  for (double th : {0.5, 1.0, 1.5}) {  // outgoing: r grows monotonically
    PhasePoint p = st.backwardRay(th, 0.0);
    struct Sys {
      const Spacetime& st;
      double r_stop;
      int dir;
      void rhs(const std::array<double, 8>& y, std::array<double, 8>& dy) const {
        Vec4 x{y[0], y[1], y[2], y[3]}, k{y[4], y[5], y[6], y[7]}, a, b;
        st.hamiltonianGradient(x, k, a, b);
        for (int i = 0; i < 4; ++i) {
          dy[i] = b[i];
          dy[4 + i] = -a[i];
        }
      }
      double maxStep(const std::array<double, 8>&, const std::array<double, 8>&) const {
        return 1.0;
      }
      double event(const std::array<double, 8>& y) const { return dir * (y[1] - r_stop); }
      Flight check(const std::array<double, 8>& y, const std::array<double, 8>&) const {
        return event(y) >= -1e-9 ? Flight::kEscaped : Flight::kContinue;
      }
    };
    std::array<double, 8> y{p.x[0], p.x[1], p.x[2], p.x[3], p.k[0], p.k[1], p.k[2], p.k[3]};
    IntegrationStats s1, s2;
    Sys out{st, 50.0, +1};
    ASSERT_EQ(integrate(out, y, 0.01, tight(), s1), Flight::kEscaped);
    for (int i = 4; i < 8; ++i) y[i] = -y[i];
    Sys back{st, 10.0, -1};
    ASSERT_EQ(integrate(back, y, 0.01, tight(), s2), Flight::kEscaped);
    EXPECT_NEAR(y[1], 10.0, 1e-8);
    EXPECT_NEAR(y[3], 0.0, 1e-9) << th;  // back at azimuth 0
    EXPECT_NEAR(-y[5], p.k[1], 1e-9);    // radial momentum restored
  }
}

}  // namespace
}  // namespace relcam::physics
