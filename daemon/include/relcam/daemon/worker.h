#pragma once
// relcam-worker: the process that runs jobs for relcamd.
//
// relcamd itself links nothing heavy (OpenImageIO alone costs 0.4 s to load here), so it is
// READY within milliseconds, and a crash in a renderer or a decoder cannot take the service
// down: relcamd spawns one persistent worker, sends it jobs and reads its events, and restarts it
// (resuming the job at its checkpoint) if it dies. The worker dies with relcamd
// (PR_SET_PDEATHSIG). Protocol: one JSON object per line.
//
//   relcamd -> worker (stdin)
//     {"cmd":"run","id":ID,"job_file":PATH,"out_dir":DIR,"cache":DIR,"threads":N,
//      "inputs":[DIR...],"limits":{...}}
//     {"cmd":"stop"}      finish the current frame, checkpoint, report "stopped"
//   worker -> relcamd (stdout)
//     {"event":"ready","pid":PID}
//     {"event":"progress","id":ID,"stage":S,"frames_done":K,"frames_total":N,"fraction":F}
//     {"event":"log","id":ID,"msg":TEXT}
//     {"event":"end","id":ID,"status":"done"|"stopped"|"failed","result":{...},
//      "error":{"code":C,"message":M,"errno":E}}
// EOF on stdin: stop and exit; a run still queued at EOF is never started (no one would read
// its events, and a restarted relcamd runs the job itself).
//
// relcamd starts it as `relcam-worker --parent PID`. The worker checks, after arming
// PR_SET_PDEATHSIG, that PID is still its parent: a relcamd killed between the spawn and that
// check would otherwise leave an orphan running the job beside the next relcamd's worker.

#include <sys/types.h>

namespace relcam::daemon {

/// The worker's main loop on the given descriptors. `parent` is relcamd's pid; 0 takes the
/// parent found at entry (a worker started by hand). Returns the exit code: 1 when the parent
/// is already gone.
int workerMain(int in_fd, int out_fd, pid_t parent = 0);

}  // namespace relcam::daemon
