#pragma once
// The Ceres set-up calib's three bundle adjustments share (board fit, rig calibration, stitch):
// a dense Schur solve that eliminates the group-0 blocks (points or poses) first, quiet unless
// RELCAM_CALIB_TRACE is set, when Ceres prints its per-iteration table on stdout.
#include <ceres/ceres.h>

#include <algorithm>
#include <cstdlib>
#include <memory>

namespace relcam::calib::detail {

struct SolverTolerances {
  double function = 1e-10;
  double parameter = 1e-10;
  double gradient = 1e-12;
};

inline ceres::Solver::Options schurSolverOptions(
    int max_iterations, int threads, const SolverTolerances& tol,
    std::shared_ptr<ceres::ParameterBlockOrdering> ordering) {
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_SCHUR;
  so.linear_solver_ordering = std::move(ordering);
  so.max_num_iterations = max_iterations;
  so.num_threads = std::max(1, threads);
  so.function_tolerance = tol.function;
  so.parameter_tolerance = tol.parameter;
  so.gradient_tolerance = tol.gradient;
  so.minimizer_progress_to_stdout = std::getenv("RELCAM_CALIB_TRACE") != nullptr;
  if (!so.minimizer_progress_to_stdout) so.logging_type = ceres::SILENT;
  return so;
}

}  // namespace relcam::calib::detail
