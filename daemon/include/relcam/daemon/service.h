#pragma once
// relcamd's main loop: a systemd Type=notify service (sd_notify(3)) that takes jobs from the
// spool and runs them, checkpointed, in persistent relcam-worker processes (worker.h): relcamd
// links nothing heavy, so it is READY at once, and a crashed worker is restarted and its job
// resumed (a job that kills the worker three times fails). Two slots, one worker each: at most
// one job that captures (the rig is exclusive) and, beside it, one that does not.
//
//   start:    create the spool, READY=1, start the worker, resume jobs left in cur/ (a crash
//             or a reboot), then the queue by priority (ties: oldest first)
//   loop:     epoll over signalfd (TERM, INT, HUP), inotify (new/, cancel/), a watchdog
//             timerfd (WATCHDOG=1 every WatchdogSec/2 when systemd asks for it) and the
//             worker's event pipe; no polling, so an idle daemon uses no CPU
//   STATUS=   the running jobs and their progress, or "idle"
//   SIGHUP:   re-reads the configuration (roots, limits, threads) for the next job
//   SIGTERM:  STOPPING=1, the worker stops after its current frame (checkpoint written),
//             the job stays in cur/ to resume at the next start, exit 0
//   cancel:   `relcam cancel` drops spool/cancel/ID: a queued job fails at once as cancelled,
//             a running one after its current frame
// Logs go to stderr with sd-daemon priority prefixes (<3> error, <4> warning, <6> info), or,
// when stderr is the journal's stream, to the journal with JOB_ID= and STAGE= fields
// (journal.h); each job's lines also to logs/ID.log.

#include <filesystem>
#include <iosfwd>
#include <optional>

#include "relcam/daemon/config.h"

namespace relcam::daemon {

struct ServiceOptions {
  std::optional<std::filesystem::path> config_path;  ///< re-read on SIGHUP
  DaemonConfig config;
  /// Exit when the queue is empty (for tests and batch use) instead of waiting for jobs.
  bool exit_when_idle = false;
  /// The worker executable (default: relcam-worker beside relcamd, else
  /// /usr/libexec/relcam/relcam-worker).
  std::filesystem::path worker;
};

/// Runs until SIGTERM or SIGINT (or an empty queue with exit_when_idle). Returns the exit code.
[[nodiscard]] int runService(const ServiceOptions& options);

}  // namespace relcam::daemon
