// relcam-calib: the thin entry point of calib/src/cli.cpp.
#include <iostream>
#include <string>
#include <vector>

#include "relcam/calib/cli.h"

int main(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  return relcam::calib::calibMain(args, std::cout, std::cerr);
}
