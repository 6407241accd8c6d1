// relcam: command-line entry point (see relcam/daemon/cli.h).
#include <iostream>

#include "relcam/daemon/cli.h"

int main(int argc, char** argv) {
  std::ios::sync_with_stdio(false);
  return relcam::cli::runCli(argc, argv, std::cin, std::cout, std::cerr);
}
