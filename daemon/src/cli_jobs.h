#pragma once
// `relcam submit|list|status|cancel|logs|run` (cli_jobs.cpp): the daemon's client side, and the
// same pipeline in the foreground.
#include <CLI/CLI.hpp>
#include <functional>
#include <iosfwd>
#include <optional>

namespace relcam::cli {

/// Adds the job subcommands; the returned function runs the parsed one (nullopt if none).
std::function<std::optional<int>()> addJobCommands(CLI::App& app, std::ostream& out,
                                                   std::ostream& err);

}  // namespace relcam::cli
