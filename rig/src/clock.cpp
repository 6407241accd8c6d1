#include "relcam/rig/clock.h"

#include <fmt/chrono.h>
#include <fmt/format.h>

#include <thread>

namespace relcam::rig {

Clock::TimePoint SystemClock::now() const {
  return std::chrono::time_point_cast<Duration>(std::chrono::steady_clock::now());
}

void SystemClock::sleepFor(Duration d) {
  if (d > Duration::zero()) std::this_thread::sleep_for(d);
}

std::chrono::system_clock::time_point SystemClock::wallNow() const {
  return std::chrono::system_clock::now();
}

ManualClock::ManualClock(std::chrono::system_clock::time_point wall_epoch)
    : wall_epoch_(wall_epoch) {}

Clock::TimePoint ManualClock::now() const {
  std::scoped_lock lock(mutex_);
  return TimePoint(elapsed_);
}

void ManualClock::sleepFor(Duration d) {
  if (d <= Duration::zero()) return;
  std::scoped_lock lock(mutex_);
  elapsed_ += d;
}

std::chrono::system_clock::time_point ManualClock::wallNow() const {
  std::scoped_lock lock(mutex_);
  return wall_epoch_ + std::chrono::duration_cast<std::chrono::system_clock::duration>(elapsed_);
}

std::string formatUtc(std::chrono::system_clock::time_point t) {
  const auto secs = std::chrono::floor<std::chrono::seconds>(t);
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(t - secs).count();
  return fmt::format("{:%Y-%m-%dT%H:%M:%S}.{:03d}Z",
                     fmt::gmtime(std::chrono::system_clock::to_time_t(secs)), ms);
}

}  // namespace relcam::rig
