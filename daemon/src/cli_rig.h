#pragma once
// `relcam rig status|move|park` and `relcam capture` (cli_rig.cpp).
#include <CLI/CLI.hpp>
#include <functional>
#include <iosfwd>
#include <optional>

namespace relcam::cli {

/// Adds the rig subcommands; the returned function runs the parsed one (nullopt if none).
std::function<std::optional<int>()> addRigCommands(CLI::App& app, std::ostream& out,
                                                   std::ostream& err);

}  // namespace relcam::cli
