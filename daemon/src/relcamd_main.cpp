#include "relcam/daemon/relcamd.h"

int main(int argc, char** argv) { return relcam::daemon::relcamdMain(argc, argv); }
