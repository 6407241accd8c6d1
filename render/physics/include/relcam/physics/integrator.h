#pragma once
// Adaptive explicit Runge-Kutta integration of autonomous ODE systems y' = f(y) in a fixed-size
// state, with the stopping tests and step caps of the geodesic tracer.
//
// Methods:
//  * kRk4     classic fourth-order Runge-Kutta with step doubling (the paper's integrator): the
//             difference of one full and two half steps estimates the error; the accepted value
//             is the locally extrapolated one (order 5). 11 f-evaluations per step.
//  * kDopri5  Dormand-Prince 5(4), FSAL, 6 f-evaluations per step.
//  * kRkf78   Fehlberg 7(8) (coefficients from Boost.Odeint), 13 f-evaluations per step.
// Every method has dense output by cubic Hermite interpolation of (y, f) at both ends of a step;
// the driver uses it to locate an event (a sign change of System::event) and then lands on it
// with one exact partial step.
//
// Error control: err = max_i |e_i| / (atol + rtol * max(|y_i|, |y_new_i|)); a step is accepted
// when err <= 1 and the next step is h * clamp(0.8 err^(-1/(q+1)), 0.2, 5), q the error order.

#include <algorithm>
#include <array>
#include <boost/numeric/odeint/stepper/runge_kutta_fehlberg78.hpp>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string_view>

#include "relcam/common/error.h"
#include "relcam/physics/ray.h"
#include "relcam/physics/spacetime.h"

namespace relcam::physics {

enum class IntegratorKind { kRk4, kDopri5, kRkf78 };

[[nodiscard]] std::string_view integratorName(IntegratorKind k);
[[nodiscard]] Expected<IntegratorKind> parseIntegrator(std::string_view name);

struct IntegratorConfig {
  IntegratorKind kind = IntegratorKind::kRkf78;
  double rtol = 1e-11;               ///< relative local error tolerance per step
  double atol = 1e-11;               ///< absolute local error tolerance per step
  std::uint32_t max_steps = 200000;  ///< work budget: beyond it the ray is flagged trapped
  double max_affine = 1e15;  ///< affine-parameter budget (a backstop; max_steps bounds the work)
};

struct IntegrationStats {
  std::uint32_t steps = 0;
  std::uint32_t rejected = 0;
  std::uint32_t rhs_evals = 0;
};

/// A RayResult with the status a finished integration implies and its work figures; the value
/// fields stay NaN for the caller to fill on escape.
inline RayResult rayFromIntegration(Flight fl, const IntegrationStats& st) {
  RayResult r;
  r.status = fl == Flight::kEscaped    ? RayStatus::kEscaped
             : fl == Flight::kCaptured ? RayStatus::kCaptured
                                       : RayStatus::kTrapped;
  r.steps = st.steps;
  r.rejected = st.rejected;
  r.rhs_evals = st.rhs_evals;
  return r;
}

namespace detail {

template <std::size_t N>
using State = std::array<double, N>;

/// Scaled max norm over the first `n` components (a system may leave monitors out).
template <std::size_t N>
double errorNorm(const State<N>& y0, const State<N>& y1, const State<N>& e, double atol,
                 double rtol, std::size_t n = N) {
  double m = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double sc = atol + rtol * std::max(std::abs(y0[i]), std::abs(y1[i]));
    m = std::max(m, std::abs(e[i]) / sc);
  }
  return std::isfinite(m) ? m : std::numeric_limits<double>::infinity();
}

/// Classic RK4 step from (y0, f0) over h; 3 new evaluations.
template <class Sys, std::size_t N>
void rk4Step(Sys& sys, const State<N>& y0, const State<N>& f0, double h, State<N>& y1,
             IntegrationStats& st) {
  State<N> k2, k3, k4, t;
  for (std::size_t i = 0; i < N; ++i) t[i] = y0[i] + 0.5 * h * f0[i];
  sys.rhs(t, k2);
  for (std::size_t i = 0; i < N; ++i) t[i] = y0[i] + 0.5 * h * k2[i];
  sys.rhs(t, k3);
  for (std::size_t i = 0; i < N; ++i) t[i] = y0[i] + h * k3[i];
  sys.rhs(t, k4);
  st.rhs_evals += 3;
  for (std::size_t i = 0; i < N; ++i) {
    y1[i] = y0[i] + h / 6.0 * (f0[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
  }
}

/// One trial step of the chosen method: fills y1 and the error estimate e.
/// On return for kDopri5, f1 holds f(y1) (FSAL) and have_f1 is true.
template <class Sys, std::size_t N>
void trialStep(IntegratorKind kind, Sys& sys, const State<N>& y0, const State<N>& f0, double h,
               State<N>& y1, State<N>& e, State<N>& f1, bool& have_f1, IntegrationStats& st) {
  have_f1 = false;
  switch (kind) {
    case IntegratorKind::kRk4: {
      State<N> full, half, fm;
      rk4Step(sys, y0, f0, h, full, st);
      rk4Step(sys, y0, f0, 0.5 * h, half, st);
      sys.rhs(half, fm);
      st.rhs_evals += 1;
      rk4Step(sys, half, fm, 0.5 * h, y1, st);
      for (std::size_t i = 0; i < N; ++i) {
        e[i] = (y1[i] - full[i]) / 15.0;
        y1[i] += e[i];  // local extrapolation
      }
      return;
    }
    case IntegratorKind::kDopri5: {
      // Dormand & Prince (1980) tableau.
      constexpr double a21 = 1.0 / 5.0;
      constexpr double a31 = 3.0 / 40.0, a32 = 9.0 / 40.0;
      constexpr double a41 = 44.0 / 45.0, a42 = -56.0 / 15.0, a43 = 32.0 / 9.0;
      constexpr double a51 = 19372.0 / 6561.0, a52 = -25360.0 / 2187.0, a53 = 64448.0 / 6561.0,
                       a54 = -212.0 / 729.0;
      constexpr double a61 = 9017.0 / 3168.0, a62 = -355.0 / 33.0, a63 = 46732.0 / 5247.0,
                       a64 = 49.0 / 176.0, a65 = -5103.0 / 18656.0;
      constexpr double b1 = 35.0 / 384.0, b3 = 500.0 / 1113.0, b4 = 125.0 / 192.0,
                       b5 = -2187.0 / 6784.0, b6 = 11.0 / 84.0;
      constexpr double e1 = 71.0 / 57600.0, e3 = -71.0 / 16695.0, e4 = 71.0 / 1920.0,
                       e5 = -17253.0 / 339200.0, e6 = 22.0 / 525.0, e7 = -1.0 / 40.0;
      State<N> k2, k3, k4, k5, k6, t;
      for (std::size_t i = 0; i < N; ++i) t[i] = y0[i] + h * a21 * f0[i];
      sys.rhs(t, k2);
      for (std::size_t i = 0; i < N; ++i) t[i] = y0[i] + h * (a31 * f0[i] + a32 * k2[i]);
      sys.rhs(t, k3);
      for (std::size_t i = 0; i < N; ++i)
        t[i] = y0[i] + h * (a41 * f0[i] + a42 * k2[i] + a43 * k3[i]);
      sys.rhs(t, k4);
      for (std::size_t i = 0; i < N; ++i)
        t[i] = y0[i] + h * (a51 * f0[i] + a52 * k2[i] + a53 * k3[i] + a54 * k4[i]);
      sys.rhs(t, k5);
      for (std::size_t i = 0; i < N; ++i)
        t[i] = y0[i] + h * (a61 * f0[i] + a62 * k2[i] + a63 * k3[i] + a64 * k4[i] + a65 * k5[i]);
      sys.rhs(t, k6);
      for (std::size_t i = 0; i < N; ++i)
        y1[i] = y0[i] + h * (b1 * f0[i] + b3 * k3[i] + b4 * k4[i] + b5 * k5[i] + b6 * k6[i]);
      sys.rhs(y1, f1);
      st.rhs_evals += 6;
      have_f1 = true;
      for (std::size_t i = 0; i < N; ++i) {
        e[i] = h * (e1 * f0[i] + e3 * k3[i] + e4 * k4[i] + e5 * k5[i] + e6 * k6[i] + e7 * f1[i]);
      }
      return;
    }
    case IntegratorKind::kRkf78: {
      using Stepper = boost::numeric::odeint::runge_kutta_fehlberg78<State<N>>;
      Stepper stepper;
      auto f = [&sys, &st](const State<N>& x, State<N>& dxdt, double /*t*/) {
        sys.rhs(x, dxdt);
        ++st.rhs_evals;
      };
      stepper.do_step(f, y0, f0, 0.0, y1, h, e);
      return;
    }
  }
}

inline int errorOrder(IntegratorKind kind) {
  switch (kind) {
    case IntegratorKind::kRk4: return 4;
    case IntegratorKind::kDopri5: return 4;
    case IntegratorKind::kRkf78: return 7;
  }
  return 4;
}

/// Cubic Hermite interpolation over a step: s in [0, 1].
template <std::size_t N>
State<N> hermite(const State<N>& y0, const State<N>& f0, const State<N>& y1, const State<N>& f1,
                 double h, double s) {
  const double s2 = s * s, s3 = s2 * s;
  const double h00 = 2 * s3 - 3 * s2 + 1, h10 = s3 - 2 * s2 + s, h01 = -2 * s3 + 3 * s2,
               h11 = s3 - s2;
  State<N> y;
  for (std::size_t i = 0; i < N; ++i) {
    y[i] = h00 * y0[i] + h10 * h * f0[i] + h01 * y1[i] + h11 * h * f1[i];
  }
  return y;
}

}  // namespace detail

/// Components under error control: Sys::kErrorComponents when the system declares it (trailing
/// components are then monitors), else all N.
template <class Sys, std::size_t N>
constexpr std::size_t errorComponents() {
  if constexpr (requires { Sys::kErrorComponents; }) {
    return Sys::kErrorComponents;
  } else {
    return N;
  }
}

/// Integrates `sys` from `y` with first step `h0` until sys.check() stops the ray.
///
/// Sys must provide:
///   void rhs(const State& y, State& dydl);
///   double maxStep(const State& y, const State& dydl) const;   // affine step cap
///   Flight check(const State& y, const State& dydl);           // after each accepted step
///   double event(const State& y) const;  // the driver lands exactly where it crosses 0 upward
template <class Sys, std::size_t N>
Flight integrate(Sys& sys, std::array<double, N>& y, double h0, const IntegratorConfig& cfg,
                 IntegrationStats& st) {
  using S = detail::State<N>;
  const double exponent = -1.0 / (detail::errorOrder(cfg.kind) + 1.0);
  // Safety factor of the step controller: 0.8 rather than the textbook 0.9 cut the rejected
  // steps on the warp wall from 13 to 3 per ray (319 -> 277 evaluations, bench ray at 0.5 rad).
  constexpr double kSafety = 0.8;
  S f0;
  sys.rhs(y, f0);
  st.rhs_evals += 1;
  double h = h0;
  double affine = 0.0;
  bool last_rejected = false;
  double g0 = sys.event(y);
  while (true) {
    if (st.steps >= cfg.max_steps || affine > cfg.max_affine) return Flight::kTrapped;
    h = std::min(h, sys.maxStep(y, f0));
    if (!(h > 1e-15 * (affine + h0))) return Flight::kTrapped;  // step-size underflow or NaN
    S y1, e, f1;
    bool have_f1 = false;
    detail::trialStep(cfg.kind, sys, y, f0, h, y1, e, f1, have_f1, st);
    const double err = detail::errorNorm(y, y1, e, cfg.atol, cfg.rtol, errorComponents<Sys, N>());
    if (!(err <= 1.0)) {
      ++st.rejected;
      const double fac =
          std::isfinite(err) ? std::max(0.2, kSafety * std::pow(err, exponent)) : 0.2;
      h *= fac;
      last_rejected = true;
      continue;
    }
    if (!have_f1) {
      sys.rhs(y1, f1);
      st.rhs_evals += 1;
    }
    // Locate an upward crossing of the event on the Hermite interpolant (Illinois false
    // position), then land on it with an exact partial step from the start of this step; repeat
    // on the shorter, more accurate interpolant while the landing still overshoots. A landing
    // just short of the crossing is kept: the next step finds the crossing again.
    for (int pass = 0; pass < 4 && g0 < 0.0 && sys.event(y1) > 0.0; ++pass) {
      const double g1 = sys.event(y1);
      double sa = 0.0, sb = 1.0, ga = g0, gb = g1;
      int side = 0;
      for (int it = 0; it < 60 && (sb - sa) > 1e-14; ++it) {
        double sm = (sa * gb - sb * ga) / (gb - ga);
        if (!(sm > sa && sm < sb)) sm = 0.5 * (sa + sb);
        const double gm = sys.event(detail::hermite(y, f0, y1, f1, h, sm));
        if (gm >= 0.0) {
          sb = sm;
          gb = gm;
          if (side == -1) ga *= 0.5;
          side = -1;
        } else {
          sa = sm;
          ga = gm;
          if (side == +1) gb *= 0.5;
          side = +1;
        }
      }
      const double hs = sb * h;
      S ye, ee, fe;
      bool have_fe = false;
      detail::trialStep(cfg.kind, sys, y, f0, hs, ye, ee, fe, have_fe, st);
      if (!have_fe) {
        sys.rhs(ye, fe);
        st.rhs_evals += 1;
      }
      y1 = ye;
      f1 = fe;
      h = hs;
    }
    y = y1;
    f0 = f1;
    g0 = sys.event(y);
    affine += h;
    ++st.steps;
    const Flight fl = sys.check(y, f0);
    if (fl != Flight::kContinue) return fl;
    double fac = err > 0.0 ? kSafety * std::pow(err, exponent) : 5.0;
    fac = std::clamp(fac, 0.2, 5.0);
    if (last_rejected) fac = std::min(fac, 1.0);
    last_rejected = false;
    h *= fac;
  }
}

}  // namespace relcam::physics
