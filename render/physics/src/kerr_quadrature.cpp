#include <algorithm>
#include <boost/math/quadrature/tanh_sinh.hpp>
#include <boost/math/special_functions/ellint_1.hpp>
#include <boost/math/special_functions/jacobi_elliptic.hpp>
#include <cmath>
#include <exception>
#include <numbers>
#include <optional>

#include "relcam/physics/kerr.h"

namespace relcam::physics {
namespace {

constexpr double kM = 1.0;
constexpr double kPi = std::numbers::pi;
/// Relative termination tolerance of the quadrature (it converges double-exponentially, so
/// the result is usually far better).
constexpr double kQuadTol = 1e-13;

/// S(u) = c4 u^4 + c3 u^3 + c2 u^2 + 1 and its derivatives.
struct Quartic {
  double c4, c3, c2;
  [[nodiscard]] double operator()(double u) const { return ((c4 * u + c3) * u + c2) * u * u + 1.0; }
  [[nodiscard]] double d1(double u) const { return ((4 * c4 * u + 3 * c3) * u + 2 * c2) * u; }
  [[nodiscard]] double d2(double u) const { return (12 * c4 * u + 6 * c3) * u + 2 * c2; }
  [[nodiscard]] double d3(double u) const { return 24 * c4 * u + 6 * c3; }
  [[nodiscard]] double d4() const { return 24 * c4; }
};

}  // namespace

struct KerrQuadrature::Impl {
  double a, r_obs, u_o, u_p, theta_c, twist_offset, ratio;
  // Boost 1.74 defines integrate() without const; the quadrature object itself is only read
  // after construction apart from its internally synchronised lazy refinement levels.
  mutable boost::math::quadrature::tanh_sinh<double> ts{12};
};

KerrQuadrature::KerrQuadrature(double a, double r_obs) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.a = a;
  m.r_obs = r_obs;
  m.u_o = 1.0 / r_obs;
  m.u_p = 1.0 / kerrPolarPhotonOrbit(a);
  m.theta_c = kerrCriticalAngle(a, r_obs);
  m.twist_offset = kerrTwistOffset(a, r_obs);
  const double delta = kerrDelta(a, r_obs);
  m.ratio = std::sqrt((r_obs * r_obs + a * a) / delta);
}
KerrQuadrature::~KerrQuadrature() = default;
KerrQuadrature::KerrQuadrature(KerrQuadrature&&) noexcept = default;
KerrQuadrature& KerrQuadrature::operator=(KerrQuadrature&&) noexcept = default;

RayResult KerrQuadrature::eval(double theta_obs) const {
  // The substitutions below keep every integrand finite; should tanh-sinh still meet a
  // non-finite value (boost::math::evaluation_error), the ray is reported trapped rather than
  // aborting the caller (a renderer worker, relcam map).
  try {
    const Impl& m = *impl_;
    if (!(theta_obs < m.theta_c)) return RayResult::notEscaped(RayStatus::kCaptured);
    const double a = m.a, a2 = a * a, ro = m.r_obs, uo = m.u_o;
    const double w = ro * ro + a2, delta = kerrDelta(a, ro);
    const double st = std::sin(theta_obs), ct = std::cos(theta_obs);
    const double K = w * w * st * st / delta;  // k_t = 1
    // S(u) = (1 + a^2 u^2)^2 - K u^2 (1 - 2Mu + a^2 u^2).
    const Quartic S{a2 * (a2 - K), 2.0 * kM * K, 2.0 * a2 - K};
    auto twist = [&](double u) { return -2.0 * kM * a * u / (1.0 - 2.0 * kM * u + a2 * u * u); };

    double tau = 0.0, phi = 0.0;
    auto smooth = [&](double lo, double hi) {  // S > 0 on [lo, hi]
      if (!(hi > lo)) return;
      tau += m.ts.integrate([&](double u) { return 1.0 / std::sqrt(S(u)); }, lo, hi, kQuadTol);
      if (a != 0.0) {
        phi +=
            m.ts.integrate([&](double u) { return twist(u) / std::sqrt(S(u)); }, lo, hi, kQuadTol);
      }
    };
    // [lo, u_o] when u_o is (nearly) the turning point, S(u_o) ~ 0 (theta_obs ~ 90 deg): with
    // u = u_o - s^2, S(u_o - d) = S(u_o) + d q(d), q the exact Taylor quotient of the quartic at
    // u_o, the integrand 2 / sqrt(S(u_o) / s^2 + q(s^2)) stays bounded. Integrating 1 / sqrt(S)
    // up to u_o directly meets S = 0 there in floating point (tanh-sinh then throws: at exactly
    // 90 deg, r_obs = 8.4746, a = 0.9).
    // S(u_o) = w^2 cos^2(theta_obs) / r_o^4 exactly (k_t = 1): no cancellation near 90 deg, where
    // the quartic's O(1) terms cancel to O(cos^2) and S(u_o) itself has only ~1e-16 absolute
    // accuracy (which cost up to 2e-8 rad in theta_src within 1e-5 rad of 90 deg).
    const double s_obs = w * w * ct * ct / (ro * ro * ro * ro);
    auto nearTurning = [&](double lo) {
      const double s0 = s_obs;
      const double e1 = S.d1(uo), e2 = S.d2(uo), e3 = S.d3(uo), e4 = S.d4();
      auto q = [&](double d) { return -e1 + d * (0.5 * e2 - d * (e3 / 6.0 - d * e4 / 24.0)); };
      auto inv = [&](double sv) {  // 2 s / sqrt(S(u_o - s^2))
        const double d = sv * sv;
        if (s0 == 0.0) return 2.0 / std::sqrt(q(d));
        return sv == 0.0 ? 0.0 : 2.0 / std::sqrt(s0 / d + q(d));  // s0 / d: inf when d underflows
      };
      const double smax = std::sqrt(std::max(0.0, uo - lo));
      if (!(smax > 0.0)) return;
      tau += m.ts.integrate(inv, 0.0, smax, kQuadTol);
      if (a != 0.0) {
        phi += m.ts.integrate([&](double sv) { return twist(uo - sv * sv) * inv(sv); }, 0.0, smax,
                              kQuadTol);
      }
    };
    if (ct >= 0.0) {
      // Outgoing: 0..u_o. An observer inside the photon orbit sees the near-double root of S at
      // u_p inside the interval: split there so it is an endpoint of the quadrature.
      const double lo = uo > m.u_p ? m.u_p : 0.0;
      if (uo > m.u_p) smooth(0.0, m.u_p);
      if (s_obs < 1e-3) {
        nearTurning(lo);
      } else {
        smooth(lo, uo);
      }
    } else {
      // Ingoing (possible only for r_o > r_p): turning point u_t in [u_o, u_p], S(u_o) >= 0 >=
      // S(u_p).
      double lo = uo, hi = m.u_p;
      double ut = uo;
      // Near 90 deg the turning point lies just inside u_o: find delta = u_t - u_o itself, by
      // Newton on the Taylor series at u_o with the exact S(u_o) (u_t - u_o would lose it).
      std::optional<double> near_delta;
      if (s_obs < 1e-6) {
        const double e1 = S.d1(uo), e2 = S.d2(uo), e3 = S.d3(uo), e4 = S.d4();
        auto sd = [&](double d) {
          return s_obs + d * (e1 + d * (0.5 * e2 + d * (e3 / 6.0 + d * e4 / 24.0)));
        };
        auto sdd = [&](double d) { return e1 + d * (e2 + d * (0.5 * e3 + d * e4 / 6.0)); };
        double d = e1 < 0.0 ? -s_obs / e1 : 0.0;
        for (int it = 0; it < 8 && d > 0.0; ++it) d -= sd(d) / sdd(d);
        if (e1 < 0.0 && d >= 0.0 && std::isfinite(d) && uo + d < m.u_p) near_delta = d;
      }
      if (near_delta) {
        ut = uo + *near_delta;
      } else if (S(uo) > 0.0) {
        for (int it = 0; it < 200; ++it) {
          const double mid = 0.5 * (lo + hi);
          const double sm = S(mid);
          // Newton from the bracket's upper end when it stays inside the bracket.
          double nt = hi - S(hi) / S.d1(hi);
          const double x = (nt > lo && nt < hi) ? nt : mid;
          const double sx = x == mid ? sm : S(x);
          (sx > 0.0 ? lo : hi) = x;
          if (hi - lo <= 1e-16 * hi) break;
        }
        ut = hi;
      }
      const double d1 = S.d1(ut), d2 = S.d2(ut), d3 = S.d3(ut), d4 = S.d4();
      // S(u_t - d) / d = -S' + S'' d / 2 - S''' d^2 / 6 + S'''' d^3 / 24 (exact for a quartic).
      auto q = [&](double d) { return -d1 + d * (0.5 * d2 - d * (d3 / 6.0 - d * d4 / 24.0)); };
      auto leg = [&](double length) {  // int_{u_t - length}^{u_t} with u = u_t - s^2, du = 2 s ds
        const double smax = std::sqrt(std::max(0.0, length));
        if (!(smax > 0.0)) return;
        tau += m.ts.integrate([&](double s) { return 2.0 / std::sqrt(q(s * s)); }, 0.0, smax,
                              kQuadTol);
        if (a != 0.0) {
          phi += m.ts.integrate(
              [&](double s) { return 2.0 * twist(ut - s * s) / std::sqrt(q(s * s)); }, 0.0, smax,
              kQuadTol);
        }
      };
      leg(ut);
      leg(near_delta ? *near_delta : ut - uo);
    }

    RayResult r;
    r.status = RayStatus::kEscaped;
    r.freq_ratio = m.ratio;
    r.delta_phi = (a == 0.0 ? 0.0 : phi) - m.twist_offset;
    const double sk = std::sqrt(K);
    if (a == 0.0 || K == 0.0) {
      r.theta_src = sk * tau;
    } else if (K > a2) {
      // am(x | m) with m = a^2/K: am(x + 2 K(m)) = am(x) + pi.
      const double k = std::abs(a) / sk, x = sk * tau;
      const double kk = boost::math::ellint_1(k);
      const double n = std::round(x / (2.0 * kk));
      double cn = 0, dn = 0;
      const double sn = boost::math::jacobi_elliptic(k, x - 2.0 * n * kk, &cn, &dn);
      r.theta_src = n * kPi + std::atan2(sn, cn);
    } else {
      const double k = sk / std::abs(a);
      double cn = 0, dn = 0;
      const double sn = boost::math::jacobi_elliptic(k, std::abs(a) * tau, &cn, &dn);
      r.theta_src = std::asin(k * sn);
    }
    if (!std::isfinite(r.theta_src) || !std::isfinite(r.delta_phi)) {
      return RayResult::notEscaped(RayStatus::kTrapped);
    }
    return r;
  } catch (const std::exception&) {
    return RayResult::notEscaped(RayStatus::kTrapped);
  }
}

}  // namespace relcam::physics
