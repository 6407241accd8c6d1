#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "relcam/daemon/worker.h"

// relcam-worker [--parent PID]: started by relcamd, which passes its own pid (worker.h).
int main(int argc, char** argv) {
  pid_t parent = 0;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--parent") == 0 && i + 1 < argc) {
      char* end = nullptr;
      const long v = std::strtol(argv[++i], &end, 10);
      if (end == argv[i] || *end != '\0' || v <= 0) {
        std::fprintf(stderr, "relcam-worker: --parent wants a pid, not '%s'\n", argv[i]);
        return 2;
      }
      parent = pid_t(v);
    } else {
      std::fprintf(stderr,
                   "relcam-worker: runs jobs for relcamd over stdin/stdout; usage: relcam-worker "
                   "[--parent PID]\n");
      return 2;
    }
  }
  return relcam::daemon::workerMain(0, 1, parent);
}
