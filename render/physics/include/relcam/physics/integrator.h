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
//  * kDop853  Dormand-Prince 8(5,3) (Hairer, Norsett & Wanner, "Solving ODEs I", sec. II.10),
//             FSAL, 12 f-evaluations per step. Its error estimate blends a fifth- and a
//             third-order embedded solution, err = e5^2 / sqrt(e5^2 + 0.01 e3^2), which (unlike
//             Fehlberg's) is not blind to components that do not feed back into f.
// Every method has dense output by cubic Hermite interpolation of (y, f) at both ends of a step;
// the driver uses it to locate an event (a sign change of System::event) and then lands on it
// with one exact partial step.
//
// Error control: err = max_i |e_i| / (atol + rtol * max(|y_i|, |y_new_i|)) (DOP853: the blend
// above of two such norms); a step is accepted
// when err <= 1 and the next step is h * clamp(0.8 err^(-1/(q+1)), 0.2, 5), q the error order.

#include <algorithm>
#include <array>
#include <boost/numeric/odeint/stepper/runge_kutta_fehlberg78.hpp>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string_view>
#include <utility>

#include "relcam/common/error.h"
#include "relcam/physics/ray.h"
#include "relcam/physics/spacetime.h"

namespace relcam::physics {

enum class IntegratorKind { kRk4, kDopri5, kRkf78, kDop853 };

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

/// Dormand-Prince 8(5,3) tableau (Hairer's DOP853): stage matrix a (row s holds the coefficients
/// of stages 0..s-1; the system is autonomous, so the nodes are not needed), eighth-order
/// weights b, and the two error weights.
struct Dop853 {
  static constexpr double a[12][12] = {
      {},
      {5.26001519587677318785587544488e-2},
      {1.97250569845378994544595329183e-2, 5.91751709536136983633785987549e-2},
      {2.95875854768068491816892993775e-2, 0.0, 8.87627564304205475450678981324e-2},
      {2.41365134159266685502369798665e-1, 0.0, -8.84549479328286085344864962717e-1,
       9.24834003261792003115737966543e-1},
      {3.7037037037037037037037037037e-2, 0.0, 0.0, 1.70828608729473871279604482173e-1,
       1.25467687566822425016691814123e-1},
      {3.7109375e-2, 0.0, 0.0, 1.70252211019544039314978060272e-1,
       6.02165389804559606850219397283e-2, -1.7578125e-2},
      {3.70920001185047927108779319836e-2, 0.0, 0.0, 1.70383925712239993810214054705e-1,
       1.07262030446373284651809199168e-1, -1.53194377486244017527936158236e-2,
       8.27378916381402288758473766002e-3},
      {6.24110958716075717114429577812e-1, 0.0, 0.0, -3.36089262944694129406857109825,
       -8.68219346841726006818189891453e-1, 2.75920996994467083049415600797e1,
       2.01540675504778934086186788979e1, -4.34898841810699588477366255144e1},
      {4.77662536438264365890433908527e-1, 0.0, 0.0, -2.48811461997166764192642586468,
       -5.90290826836842996371446475743e-1, 2.12300514481811942347288949897e1,
       1.52792336328824235832596922938e1, -3.32882109689848629194453265587e1,
       -2.03312017085086261358222928593e-2},
      {-9.3714243008598732571704021658e-1, 0.0, 0.0, 5.18637242884406370830023853209,
       1.09143734899672957818500254654, -8.14978701074692612513997267357,
       -1.85200656599969598641566180701e1, 2.27394870993505042818970056734e1,
       2.49360555267965238987089396762, -3.0467644718982195003823669022},
      {2.27331014751653820792359768449, 0.0, 0.0, -1.05344954667372501984066689879e1,
       -2.00087205822486249909675718444, -1.79589318631187989172765950534e1,
       2.79488845294199600508499808837e1, -2.85899827713502369474065508674,
       -8.87285693353062954433549289258, 1.23605671757943030647266201528e1,
       6.43392746015763530355970484046e-1}};
  static constexpr double b[12] = {5.42937341165687622380535766363e-2,
                                   0.0,
                                   0.0,
                                   0.0,
                                   0.0,
                                   4.45031289275240888144113950566,
                                   1.89151789931450038304281599044,
                                   -5.8012039600105847814672114227,
                                   3.1116436695781989440891606237e-1,
                                   -1.52160949662516078556178806805e-1,
                                   2.01365400804030348374776537501e-1,
                                   4.47106157277725905176885569043e-2};
  /// b minus the third-order weights (nonzero at stages 0, 8 and 11 only).
  static constexpr double bhh0 = 0.244094488188976377952755905512,
                          bhh8 = 0.733846688281611857341361741547,
                          bhh11 = 0.220588235294117647058823529412e-1;
  /// Fifth-order error weights.
  static constexpr double e5[12] = {0.1312004499419488073250102996e-1,
                                    0.0,
                                    0.0,
                                    0.0,
                                    0.0,
                                    -0.1225156446376204440720569753e1,
                                    -0.4957589496572501915214079952,
                                    0.1664377182454986536961530415e1,
                                    -0.3503288487499736816886487290,
                                    0.3341791187130174790297318841,
                                    0.8192320648511571246570742613e-1,
                                    -0.2235530786388629525884427845e-1};
};

/// Dormand & Prince (1980) 5(4) tableau in the same layout (b over stages 0..5; the error
/// weights e5 cover stages 0..5 and, in e5_f1, the FSAL evaluation f(y1)).
struct Dopri5 {
  static constexpr double a[6][6] = {
      {},
      {1.0 / 5.0},
      {3.0 / 40.0, 9.0 / 40.0},
      {44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0},
      {19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0},
      {9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0}};
  static constexpr double b[6] = {35.0 / 384.0,     0.0,        500.0 / 1113.0, 125.0 / 192.0,
                                  -2187.0 / 6784.0, 11.0 / 84.0};
  static constexpr double e5[6] = {71.0 / 57600.0,      0.0,         -71.0 / 16695.0, 71.0 / 1920.0,
                                   -17253.0 / 339200.0, 22.0 / 525.0};
  static constexpr double e5_f1 = -1.0 / 40.0;
};

/// The embedded pairs' common shape: stage count, and whether a third-order estimate blends in.
template <class T>
inline constexpr std::size_t kStages = sizeof(T::b) / sizeof(double);
template <class T>
constexpr bool hasLowOrderEstimate() {
  return requires { T::bhh0; };
}
template <class T>
constexpr double fsalErrorWeight() {
  if constexpr (requires { T::e5_f1; }) {
    return T::e5_f1;
  } else {
    return 0.0;
  }
}

/// acc[j] = sum over q of w[q] k[q][i][j] for every lane j, over the tableau's nonzero weights
/// only: the indices are compile-time constants, so the zero entries (a third of Dop853's) cost
/// nothing (x * 0.0 is not foldable under IEEE rules, a skipped term is), and the lane loop is
/// a short fixed-length one the compiler turns into vector instructions.
template <class W, std::size_t N, std::size_t M, std::size_t S, std::size_t... Q>
inline void weighted(const double (&k)[S][N][M], std::size_t i, double (&acc)[M],
                     std::index_sequence<Q...>) {
  for (std::size_t j = 0; j < M; ++j) acc[j] = 0.0;
  auto term = [&](std::size_t q) {
    for (std::size_t j = 0; j < M; ++j) acc[j] += W::at(q) * k[q][i][j];
  };
  ((W::at(Q) != 0.0 ? term(Q) : void()), ...);
}
template <class T, std::size_t s>
struct RowA {
  static constexpr double at(std::size_t q) { return T::a[s][q]; }
};
template <class T>
struct RowB {
  static constexpr double at(std::size_t q) { return T::b[q]; }
};
template <class T>
struct RowE5 {
  static constexpr double at(std::size_t q) { return T::e5[q]; }
};

/// One step of an explicit FSAL pair (Dopri5, Dop853) for each of `m` <= M independent problems
/// of one system, stage-major and lane-innermost: stage s of every problem is formed before any
/// stage s + 1, so the right-hand sides of different problems, each a long chain of dependent
/// operations (sqrt, exp, division), overlap in the CPU, and the stage sums run over all lanes
/// at once. Problem j starts from (y0[j], f0[j] = f(y0[j])) with step h[j] and gets y1, the
/// error estimate e (and e_low for Dop853), and f1 = f(y1).
template <class T, class Sys, std::size_t N, std::size_t M>
struct TableauStep {
  const State<N>* y0[M];
  const State<N>* f0[M];
  double h[M];
  State<N>* y1[M];
  State<N>* e[M];
  State<N>* e_low[M];
  State<N>* f1[M];
  IntegrationStats* st[M];

  static constexpr std::size_t S = kStages<T>;
  using Lanes = double[N][M];  // [component][lane]

  /// k[s] = f(x) for the live lanes; the others get zeros.
  void call(Sys& sys, std::size_t m, const Lanes& x, Lanes& k) {
    for (std::size_t j = 0; j < M; ++j) {
      if (j >= m) {
        for (std::size_t i = 0; i < N; ++i) k[i][j] = 0.0;
        continue;
      }
      State<N> in, out;
      for (std::size_t i = 0; i < N; ++i) in[i] = x[i][j];
      sys.rhs(in, out);
      for (std::size_t i = 0; i < N; ++i) k[i][j] = out[i];
    }
  }

  template <std::size_t s>
  void stage(Sys& sys, std::size_t m, Lanes (&k)[S], const Lanes& y, const double (&hh)[M]) {
    Lanes t;
    for (std::size_t i = 0; i < N; ++i) {
      double acc[M];
      weighted<RowA<T, s>, N, M>(k, i, acc, std::make_index_sequence<s>{});
      for (std::size_t j = 0; j < M; ++j) t[i][j] = y[i][j] + hh[j] * acc[j];
    }
    call(sys, m, t, k[s]);
  }

  void run(Sys& sys, std::size_t m) {
    Lanes k[S], y;
    double hh[M];
    for (std::size_t j = 0; j < M; ++j) {
      const bool on = j < m;
      hh[j] = on ? h[j] : 0.0;
      for (std::size_t i = 0; i < N; ++i) {
        y[i][j] = on ? (*y0[j])[i] : 0.0;
        k[0][i][j] = on ? (*f0[j])[i] : 0.0;
      }
    }
    [&]<std::size_t... Ss>(std::index_sequence<Ss...>) { (stage<Ss + 1>(sys, m, k, y, hh), ...); }
    (std::make_index_sequence<S - 1>{});
    Lanes bsum, ynew;
    for (std::size_t i = 0; i < N; ++i) {
      weighted<RowB<T>, N, M>(k, i, bsum[i], std::make_index_sequence<S>{});
      for (std::size_t j = 0; j < M; ++j) ynew[i][j] = y[i][j] + hh[j] * bsum[i][j];
    }
    for (std::size_t j = 0; j < m; ++j) {
      for (std::size_t i = 0; i < N; ++i) (*y1[j])[i] = ynew[i][j];
      sys.rhs(*y1[j], *f1[j]);
    }
    for (std::size_t i = 0; i < N; ++i) {
      double e5[M];
      weighted<RowE5<T>, N, M>(k, i, e5, std::make_index_sequence<S>{});
      for (std::size_t j = 0; j < m; ++j) {
        (*e[j])[i] = hh[j] * (fsalErrorWeight<T>() * (*f1[j])[i] + e5[j]);
        if constexpr (hasLowOrderEstimate<T>()) {
          (*e_low[j])[i] = hh[j] * (bsum[i][j] - T::bhh0 * k[0][i][j] - T::bhh8 * k[8][i][j] -
                                    T::bhh11 * k[11][i][j]);
        } else {
          (*e_low[j])[i] = 0.0;
        }
      }
    }
    for (std::size_t j = 0; j < m; ++j) st[j]->rhs_evals += S;
  }
};

/// The scalar case of TableauStep.
template <class T, class Sys, std::size_t N>
void tableauStep(Sys& sys, const State<N>& y0, const State<N>& f0, double h, State<N>& y1,
                 State<N>& e, State<N>& e_low, State<N>& f1, IntegrationStats& st) {
  TableauStep<T, Sys, N, 1> ts{{&y0}, {&f0}, {h}, {&y1}, {&e}, {&e_low}, {&f1}, {&st}};
  ts.run(sys, 1);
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

/// One trial step of the chosen method: fills y1 and the error estimate e (for kDop853 also the
/// third-order estimate e_low; the others leave it zero).
/// On return for kDopri5 and kDop853, f1 holds f(y1) (FSAL) and have_f1 is true.
template <class Sys, std::size_t N>
void trialStep(IntegratorKind kind, Sys& sys, const State<N>& y0, const State<N>& f0, double h,
               State<N>& y1, State<N>& e, State<N>& e_low, State<N>& f1, bool& have_f1,
               IntegrationStats& st) {
  have_f1 = false;
  e_low.fill(0.0);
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
    case IntegratorKind::kDopri5:
      tableauStep<Dopri5>(sys, y0, f0, h, y1, e, e_low, f1, st);
      have_f1 = true;
      return;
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
    case IntegratorKind::kDop853:
      tableauStep<Dop853>(sys, y0, f0, h, y1, e, e_low, f1, st);
      have_f1 = true;
      return;
  }
}

/// The step's scaled error: the max norm of e, or for kDop853 Hairer's blend of the fifth- and
/// third-order norms.
template <std::size_t N>
double stepError(IntegratorKind kind, const State<N>& y0, const State<N>& y1, const State<N>& e,
                 const State<N>& e3, double atol, double rtol, std::size_t n) {
  const double n5 = errorNorm(y0, y1, e, atol, rtol, n);
  if (kind != IntegratorKind::kDop853) return n5;
  const double n3 = errorNorm(y0, y1, e3, atol, rtol, n);
  const double d = n5 * n5 + 0.01 * n3 * n3;
  if (!std::isfinite(d)) return std::numeric_limits<double>::infinity();
  return d > 0.0 ? n5 * n5 / std::sqrt(d) : 0.0;
}

inline int errorOrder(IntegratorKind kind) {
  switch (kind) {
    case IntegratorKind::kRk4: return 4;
    case IntegratorKind::kDopri5: return 4;
    case IntegratorKind::kRkf78: return 7;
    case IntegratorKind::kDop853: return 7;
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

/// Safety factor of the step controller: 0.8 rather than the textbook 0.9 cut the rejected
/// steps on the warp wall from 13 to 3 per ray (319 -> 277 evaluations, bench ray at 0.5 rad).
inline constexpr double kSafety = 0.8;

/// err^exponent; the eighth-order pairs' -1/8 as three square roots (a twentieth of the warp
/// ray's time went to pow).
inline double errPower(double err, double exponent) {
  if (exponent == -0.125) return 1.0 / std::sqrt(std::sqrt(std::sqrt(err)));
  return std::pow(err, exponent);
}

/// Step factor after a rejected step of scaled error err.
inline double rejectFactor(double err, double exponent) {
  return std::isfinite(err) ? std::max(0.2, kSafety * errPower(err, exponent)) : 0.2;
}

/// Step factor after an accepted step; no growth right after a rejection.
inline double acceptFactor(double err, double exponent, bool last_rejected) {
  double fac = err > 0.0 ? kSafety * errPower(err, exponent) : 5.0;
  fac = std::clamp(fac, 0.2, 5.0);
  return last_rejected ? std::min(fac, 1.0) : fac;
}

template <class Sys, class S>
constexpr bool hasEvent() {
  return requires(const Sys& sys, const S& y) { sys.event(y); };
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
/// and may provide
///   double event(const State& y) const;  // the driver lands exactly where it crosses 0 upward
template <class Sys, std::size_t N>
Flight integrate(Sys& sys, std::array<double, N>& y, double h0, const IntegratorConfig& cfg,
                 IntegrationStats& st) {
  using S = detail::State<N>;
  const double exponent = -1.0 / (detail::errorOrder(cfg.kind) + 1.0);
  constexpr bool kEvent = detail::hasEvent<Sys, S>();
  auto event = [&](const S& p) {
    if constexpr (kEvent) {
      return sys.event(p);
    } else {
      return -1.0;
    }
  };
  S f0;
  sys.rhs(y, f0);
  st.rhs_evals += 1;
  double h = h0;
  double affine = 0.0;
  bool last_rejected = false;
  double g0 = event(y);
  while (true) {
    if (st.steps >= cfg.max_steps || affine > cfg.max_affine) return Flight::kTrapped;
    h = std::min(h, sys.maxStep(y, f0));
    if (!(h > 1e-15 * (affine + h0))) return Flight::kTrapped;  // step-size underflow or NaN
    S y1{}, e{}, e3{}, f1{};
    bool have_f1 = false;
    detail::trialStep(cfg.kind, sys, y, f0, h, y1, e, e3, f1, have_f1, st);
    const double err =
        detail::stepError(cfg.kind, y, y1, e, e3, cfg.atol, cfg.rtol, errorComponents<Sys, N>());
    if (!(err <= 1.0)) {
      ++st.rejected;
      h *= detail::rejectFactor(err, exponent);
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
    for (int pass = 0; kEvent && pass < 4 && g0 < 0.0 && event(y1) > 0.0; ++pass) {
      const double g1 = event(y1);
      double sa = 0.0, sb = 1.0, ga = g0, gb = g1;
      int side = 0;
      for (int it = 0; it < 60 && (sb - sa) > 1e-14; ++it) {
        double sm = (sa * gb - sb * ga) / (gb - ga);
        if (!(sm > sa && sm < sb)) sm = 0.5 * (sa + sb);
        const double gm = event(detail::hermite(y, f0, y1, f1, h, sm));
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
      S ye{}, ee{}, ee3{}, fe{};
      bool have_fe = false;
      detail::trialStep(cfg.kind, sys, y, f0, hs, ye, ee, ee3, fe, have_fe, st);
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
    g0 = event(y);
    affine += h;
    ++st.steps;
    const Flight fl = sys.check(y, f0);
    if (fl != Flight::kContinue) return fl;
    h *= detail::acceptFactor(err, exponent, last_rejected);
    last_rejected = false;
  }
}

/// Integrates `count` independent problems of one event-free system (no Sys::event): problem i
/// starts from init(i, y, h0) and ends in done(i, flight, y, stats), with the same steps,
/// controller and stopping rules as integrate(). Dopri5 and Dop853 run kLanes problems at a
/// time in lock-step lanes (each with its own step size; a finished lane takes the next
/// problem), so that their right-hand sides overlap in the CPU: for the warp's planar system
/// this is about twice the single-ray throughput (bench/REPORT.md). The other methods take
/// the problems one by one.
inline constexpr std::size_t kLanes = 4;

template <class Sys, std::size_t N, class Init, class Done>
void integrateMany(Sys& sys, std::size_t count, const IntegratorConfig& cfg, Init&& init,
                   Done&& done) {
  using S = detail::State<N>;
  static_assert(!detail::hasEvent<Sys, S>(), "integrateMany lands on no events");
  if (cfg.kind != IntegratorKind::kDopri5 && cfg.kind != IntegratorKind::kDop853) {
    for (std::size_t i = 0; i < count; ++i) {
      S y{};
      double h0 = 0.0;
      init(i, y, h0);
      IntegrationStats st;
      const Flight fl = integrate(sys, y, h0, cfg, st);
      done(i, fl, y, st);
    }
    return;
  }
  const double exponent = -1.0 / (detail::errorOrder(cfg.kind) + 1.0);
  struct Lane {
    S y, f0, y1, e, e_low, f1;
    double h = 0, h0 = 0, affine = 0;
    bool last_rejected = false;
    IntegrationStats st;
    std::size_t id = 0;
  };
  std::array<Lane, kLanes> lanes;
  std::array<Lane*, kLanes> live{};
  std::size_t nlive = 0, next = 0;
  auto start = [&](Lane& L) {
    L = Lane{};
    L.id = next++;
    init(L.id, L.y, L.h0);
    L.h = L.h0;
    sys.rhs(L.y, L.f0);
    L.st.rhs_evals = 1;
  };
  for (Lane& L : lanes) {
    if (next >= count) break;
    start(L);
    live[nlive++] = &L;
  }
  // Ends lane k of the live set with `fl`; refills it from the queue or drops it.
  auto finish = [&](std::size_t k, Flight fl) {
    Lane& L = *live[k];
    done(L.id, fl, L.y, L.st);
    if (next < count) {
      start(L);
      return true;
    }
    live[k] = live[--nlive];
    return false;
  };
  while (nlive > 0) {
    // Budgets and step caps; lanes that stop here are refilled before the step.
    for (std::size_t k = 0; k < nlive;) {
      Lane& L = *live[k];
      if (L.st.steps >= cfg.max_steps || L.affine > cfg.max_affine) {
        finish(k, Flight::kTrapped);
        continue;
      }
      L.h = std::min(L.h, sys.maxStep(L.y, L.f0));
      if (!(L.h > 1e-15 * (L.affine + L.h0))) {  // step-size underflow or NaN
        finish(k, Flight::kTrapped);
        continue;
      }
      ++k;
    }
    if (nlive == 0) break;
    auto step = [&]<class T>() {
      detail::TableauStep<T, Sys, N, kLanes> ts{};
      for (std::size_t k = 0; k < nlive; ++k) {
        Lane& L = *live[k];
        ts.y0[k] = &L.y;
        ts.f0[k] = &L.f0;
        ts.h[k] = L.h;
        ts.y1[k] = &L.y1;
        ts.e[k] = &L.e;
        ts.e_low[k] = &L.e_low;
        ts.f1[k] = &L.f1;
        ts.st[k] = &L.st;
      }
      ts.run(sys, nlive);
    };
    if (cfg.kind == IntegratorKind::kDop853) {
      step.template operator()<detail::Dop853>();
    } else {
      step.template operator()<detail::Dopri5>();
    }
    for (std::size_t k = 0; k < nlive;) {
      Lane& L = *live[k];
      const double err = detail::stepError(cfg.kind, L.y, L.y1, L.e, L.e_low, cfg.atol, cfg.rtol,
                                           errorComponents<Sys, N>());
      if (!(err <= 1.0)) {
        ++L.st.rejected;
        L.h *= detail::rejectFactor(err, exponent);
        L.last_rejected = true;
        ++k;
        continue;
      }
      L.y = L.y1;
      L.f0 = L.f1;
      L.affine += L.h;
      ++L.st.steps;
      const Flight fl = sys.check(L.y, L.f0);
      if (fl != Flight::kContinue) {
        if (finish(k, fl)) ++k;
        continue;
      }
      L.h *= detail::acceptFactor(err, exponent, L.last_rejected);
      L.last_rejected = false;
      ++k;
    }
  }
}

}  // namespace relcam::physics
