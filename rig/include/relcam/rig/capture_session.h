#pragma once
// CaptureSession: runs a CapturePlan on a Mount and a Camera into a capture set.
// Per shot: move (the mount waits for arrival and settles), capture a frame exposed after the
// move ended, write the image and its record atomically. Shots already in the set are skipped
// (resume). A failed step is retried up to max_attempts times in all when the failure is an
// I/O fault (kIo: unplugged, timeout, latched error flags, stalled camera), reconnecting the
// device first; other errors (limits, configuration) fail at once. With device_wait, a fault
// that outlasts those attempts parks the head and waits for the devices to answer again
// (probing every retry_delay), once per shot, then tries the shot afresh. On any failure and on
// stop the head is parked (best effort) before run() returns; an emergency stop is not parked.

#include <atomic>
#include <chrono>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "relcam/rig/camera.h"
#include "relcam/rig/capture_plan.h"
#include "relcam/rig/capture_set.h"
#include "relcam/rig/clock.h"
#include "relcam/rig/mount.h"

namespace relcam::rig {

struct CaptureProgress {
  enum class Event {
    kSkipped,
    kMoving,
    kCapturing,
    kWritten,
    kRetry,
    kParked,
    kFailed,
    kWaiting,     ///< waiting for a device to come back (message: the fault)
    kDeviceBack,  ///< the devices answer again; the shot is tried afresh
  };
  Event event = Event::kMoving;
  std::size_t shot = 0;   ///< plan index
  std::size_t done = 0;   ///< shots in the set
  std::size_t total = 0;  ///< shots in the plan
  int attempt = 1;
  std::string message;  ///< the error for kRetry / kFailed
};

/// Where the time went, on the session's Clock (simulated time for the simulator).
struct CaptureBudget {
  Clock::Duration move{0};     ///< moveTo, settle included
  Clock::Duration capture{0};  ///< waiting for and reading the frame
  Clock::Duration write{0};    ///< encoding and writing image and record
  Clock::Duration retry_wait{0};
  Clock::Duration device_wait{0};  ///< waiting for an unplugged device to return
  /// Real (steady_clock) time of this process in capture (the simulator renders here) and in
  /// write (PNG encoding, SHA-256, atomic writes): what the host adds to a real rig's time.
  std::chrono::nanoseconds host_capture{0};
  std::chrono::nanoseconds host_write{0};
};

struct CaptureSummary {
  std::size_t total = 0;
  std::size_t captured = 0;  ///< this run
  std::size_t skipped = 0;   ///< already in the set (resume)
  std::size_t retries = 0;
  std::size_t device_waits = 0;  ///< faults waited out (the device came back)
  bool complete = false;
  CaptureSetWriter::ResumeReport resume;
  CaptureBudget budget;
};

struct CaptureOptions {
  std::filesystem::path out_dir;
  bool resume = true;    ///< continue a set in out_dir made with the same rig, camera and plan
  int max_attempts = 3;  ///< per shot, first try included
  Clock::Duration retry_delay = std::chrono::seconds(1);
  /// > 0: a fault that outlasts max_attempts parks the head and waits up to this long for the
  /// mount and the camera to answer again (an unplugged cable put back), then retries the shot
  /// with max_attempts afresh; once per shot. 0: such a fault fails the run at once.
  Clock::Duration device_wait{0};
  bool park_when_done = true;
  /// > 0: every shot is approached from the same side, through a pre-position this many degrees
  /// below the target on pan and tilt (above it where below would leave the soft limits), so
  /// gear backlash always settles the same way: the pose of a shot no longer depends on the
  /// shot before it (nor on where a resumed capture started). Rig config mount.approach_deg.
  double approach_deg = 0.0;
  std::function<void(const CaptureProgress&)> progress;
  /// Polled between shots and while waiting for a device (where no progress is reported):
  /// true stops the run as requestStop() does (the daemon's SIGTERM and cancel).
  std::function<bool()> should_stop;
  /// Rig as configured (capture.json "rig").
  nlohmann::json rig_json = nlohmann::json::object();
  /// Ground truth for each shot (the simulator's true pose), written as "truth".
  std::function<std::optional<MountPose>()> truth;
};

class CaptureSession {
 public:
  /// Everything passed in must outlive the session.
  CaptureSession(Mount& mount, Camera& camera, Clock& clock, const CapturePlan& plan,
                 CaptureOptions options);

  /// Runs to completion, to the first unrecoverable failure, or to a stop. On failure the error
  /// names the shot; the set on disk holds every shot taken before it.
  Expected<CaptureSummary> run();
  /// Thread-safe: finish the shot in flight, park, and return (run() fails with "stopped").
  void requestStop() { stop_.store(true); }
  /// Summary of the last run(), also after a failure.
  [[nodiscard]] const CaptureSummary& summary() const { return summary_; }

 private:
  void report(CaptureProgress::Event e, std::size_t shot, int attempt, std::string message = {});
  void parkQuietly();
  /// requestStop() or options.should_stop(); latches.
  bool stopRequested();
  /// Parks and probes the devices every retry_delay until they answer or device_wait is over.
  bool waitForDevices(std::size_t shot, int attempt, const Error& fault);

  Mount& mount_;
  Camera& camera_;
  Clock& clock_;
  const CapturePlan& plan_;
  CaptureOptions options_;
  std::atomic<bool> stop_{false};
  CaptureSummary summary_;
  std::size_t done_ = 0;
};

}  // namespace relcam::rig
