#include "relcam/rig/capture_session.h"

#include <fmt/format.h>

#include <algorithm>
#include <cerrno>

namespace relcam::rig {

CaptureSession::CaptureSession(Mount& mount, Camera& camera, Clock& clock, const CapturePlan& plan,
                               CaptureOptions options)
    : mount_(mount), camera_(camera), clock_(clock), plan_(plan), options_(std::move(options)) {}

void CaptureSession::report(CaptureProgress::Event e, std::size_t shot, int attempt,
                            std::string message) {
  if (!options_.progress) return;
  options_.progress(
      CaptureProgress{e, shot, done_, plan_.shots().size(), attempt, std::move(message)});
}

void CaptureSession::parkQuietly() {
  auto p = mount_.park();
  report(CaptureProgress::Event::kParked, 0, 1, p ? std::string() : p.error().describe());
}

bool CaptureSession::stopRequested() {
  if (!stop_.load() && options_.should_stop && options_.should_stop()) stop_.store(true);
  return stop_.load();
}

bool CaptureSession::waitForDevices(std::size_t shot, int attempt, const Error& fault) {
  report(CaptureProgress::Event::kWaiting, shot, attempt, fault.describe());
  camera_.close();
  parkQuietly();  // best effort: the mount may be the device that is gone
  const auto w0 = clock_.now();
  const auto deadline = w0 + options_.device_wait;
  const Clock::Duration poll =
      options_.retry_delay > Clock::Duration(0) ? options_.retry_delay : std::chrono::seconds(1);
  bool back = false;
  while (!stopRequested() && clock_.now() < deadline) {
    clock_.sleepFor(std::min(poll, deadline - clock_.now()));
    // Both devices must answer: the mount by a status read (not only an open handle), the
    // camera by opening its stream.
    if (mount_.connect() && mount_.status() && camera_.open()) {
      back = true;
      break;
    }
    camera_.close();
  }
  summary_.budget.device_wait += clock_.now() - w0;
  if (back) {
    ++summary_.device_waits;
    report(CaptureProgress::Event::kDeviceBack, shot, attempt,
           fmt::format("after {:.1f} s", std::chrono::duration<double>(clock_.now() - w0).count()));
  }
  return back;
}

Expected<CaptureSummary> CaptureSession::run() {
  summary_ = {};
  summary_.total = plan_.shots().size();
  if (options_.max_attempts < 1) {
    return fail(ErrorCode::kInvalidArgument, "max_attempts must be at least 1");
  }
  if (auto r = plan_.checkLimits(mount_.limits()); !r) return std::unexpected(r.error());
  auto writer = CaptureSetWriter::open(options_.out_dir, options_.rig_json, camera_.info().toJson(),
                                       plan_.toJson(), clock_.wallNow(), options_.resume);
  if (!writer) return std::unexpected(writer.error());
  summary_.resume = writer->resumeReport();
  done_ = writer->set().shots.size();

  auto failAndPark = [&](Error e, bool park) -> Expected<CaptureSummary> {
    report(CaptureProgress::Event::kFailed, 0, 1, e.describe());
    if (park) parkQuietly();
    return std::unexpected(std::move(e));
  };

  for (const PlannedShot& shot : plan_.shots()) {
    if (writer->has(shot.index)) {
      ++summary_.skipped;
      report(CaptureProgress::Event::kSkipped, shot.index, 1);
      continue;
    }
    if (stopRequested()) {
      return failAndPark(Error{ErrorCode::kIo,
                               fmt::format("capture stopped before shot {} ({} of {} done)",
                                           shot.index, done_, summary_.total),
                               ECANCELED},
                         true);
    }
    const MountPose target{shot.yaw_deg, shot.pitch_deg, shot.dolly_mm};
    bool waited = false;  // for a device to come back, during this shot
    for (int attempt = 1;; ++attempt) {
      auto step = [&]() -> Expected<ShotRecord> {
        if (auto c = mount_.connect(); !c) return std::unexpected(c.error());
        if (auto c = camera_.open(); !c) return std::unexpected(c.error());
        report(CaptureProgress::Event::kMoving, shot.index, attempt);
        const auto t0 = clock_.now();
        if (options_.approach_deg > 0.0) {
          const MountLimits& lim = mount_.limits();
          auto from = [a = options_.approach_deg](double t, const AxisRange& r) {
            if (t - a >= r.min) return t - a;
            return t + a <= r.max ? t + a : t;
          };
          const MountPose pre{from(target.pan_deg, lim.pan), from(target.tilt_deg, lim.tilt),
                              target.dolly_mm};
          if (auto p = mount_.moveTo(pre); !p) {
            summary_.budget.move += clock_.now() - t0;
            return std::unexpected(p.error());
          }
        }
        auto reported = mount_.moveTo(target);
        const auto t1 = clock_.now();
        summary_.budget.move += t1 - t0;
        if (!reported) return std::unexpected(reported.error());
        report(CaptureProgress::Event::kCapturing, shot.index, attempt);
        const auto h1 = std::chrono::steady_clock::now();
        auto frame = camera_.capture(t1);  // exposed after the head settled
        const auto t2 = clock_.now();
        const auto h2 = std::chrono::steady_clock::now();
        summary_.budget.host_capture += h2 - h1;
        summary_.budget.capture += t2 - t1;
        if (!frame) return std::unexpected(frame.error());
        ShotRecord rec;
        rec.index = shot.index;
        rec.stop = shot.stop;
        rec.commanded = target;
        rec.reported = *reported;
        if (options_.truth) rec.truth = options_.truth();
        rec.exposure = frame->exposure;
        rec.time = formatUtc(clock_.wallNow());
        auto written = writer->write(std::move(rec), *frame);
        summary_.budget.write += clock_.now() - t2;
        summary_.budget.host_write += std::chrono::steady_clock::now() - h2;
        return written;
      };
      auto r = step();
      if (r) {
        ++done_;
        ++summary_.captured;
        report(CaptureProgress::Event::kWritten, shot.index, attempt);
        break;
      }
      Error e = r.error();
      e.message = fmt::format(
          "shot {} (yaw {:.2f}, pitch {:.2f}{}): {}", shot.index, shot.yaw_deg, shot.pitch_deg,
          shot.dolly_mm ? fmt::format(", dolly {} mm", *shot.dolly_mm) : "", e.message);
      const bool emergency = e.sys_errno == ECANCELED;
      const bool transient = e.code == ErrorCode::kIo && !emergency;
      if (transient && attempt >= options_.max_attempts && !stop_.load() && !waited &&
          options_.device_wait > Clock::Duration(0)) {
        waited = true;
        if (waitForDevices(shot.index, attempt, e)) {
          attempt = 0;  // the shot afresh, with max_attempts attempts
          continue;
        }
        if (stop_.load()) {
          return failAndPark(Error{ErrorCode::kIo,
                                   fmt::format("capture stopped while waiting for a device at "
                                               "shot {} ({} of {} done)",
                                               shot.index, done_, summary_.total),
                                   ECANCELED},
                             true);
        }
        e.message += fmt::format(
            " (gave up after {} attempts and {:.0f} s waiting for the device to come back)",
            attempt, std::chrono::duration<double>(options_.device_wait).count());
        return failAndPark(std::move(e), true);
      }
      if (!transient || attempt >= options_.max_attempts || stop_.load()) {
        if (transient) e.message += fmt::format(" (gave up after {} attempts)", attempt);
        return failAndPark(std::move(e), !emergency);
      }
      ++summary_.retries;
      report(CaptureProgress::Event::kRetry, shot.index, attempt, e.describe());
      camera_.close();  // full teardown; reopened on the next attempt
      const auto w0 = clock_.now();
      clock_.sleepFor(options_.retry_delay);
      summary_.budget.retry_wait += clock_.now() - w0;
    }
  }
  if (auto f = writer->finish(); !f) return failAndPark(f.error(), true);
  summary_.complete = true;
  if (options_.park_when_done) parkQuietly();
  return summary_;
}

}  // namespace relcam::rig
