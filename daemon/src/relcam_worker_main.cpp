#include "relcam/daemon/worker.h"

int main() { return relcam::daemon::workerMain(0, 1); }
