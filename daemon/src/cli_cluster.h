#pragma once
// `relcam cluster submit|status|cancel` (cli_cluster.cpp): a job's frames as a Slurm job array
// (docs/cluster.md), and the stages its batch scripts run (prepare, task, finish).
#include <CLI/CLI.hpp>
#include <functional>
#include <iosfwd>
#include <optional>

namespace relcam::cli {

/// Adds `relcam cluster`; the returned function runs the parsed subcommand (nullopt if none).
std::function<std::optional<int>()> addClusterCommands(CLI::App& app, std::ostream& out,
                                                       std::ostream& err);

}  // namespace relcam::cli
