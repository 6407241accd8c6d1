#pragma once
// `relcam figures`: the paper's figures 4-7 and a warp speed-ramp movie from one panorama,
// with an index page and a contact sheet.
#include <CLI/CLI.hpp>
#include <iosfwd>
#include <string>

namespace relcam::cli::detail {

struct FiguresOptions {
  std::string panorama, out = "out";
  int width = 960, height = 540, movie_frames = 90;
  double fov_deg = 90.0;
  bool quiet = false;
};

CLI::App* addFiguresCommand(CLI::App& app, FiguresOptions& o);
int runFigures(const FiguresOptions& o, std::ostream& out, std::ostream& err);

}  // namespace relcam::cli::detail
