#pragma once
// relcamd's command line (relcamd_cli.cpp); the executable is only main().

namespace relcam::daemon {

/// Parses the options, loads the configuration and runs the service. Returns the exit code.
int relcamdMain(int argc, const char* const* argv);

}  // namespace relcam::daemon
