#pragma once
// Time for the rig: a steady clock that drivers wait on and a wall clock for timestamps.
// Drivers and simulators take a Clock& so tests run on a ManualClock: waiting advances virtual
// time instantly, and every timing figure is deterministic.

#include <chrono>
#include <mutex>
#include <string>

namespace relcam::rig {

class Clock {
 public:
  using Duration = std::chrono::nanoseconds;
  using TimePoint = std::chrono::time_point<std::chrono::steady_clock, Duration>;

  virtual ~Clock() = default;
  /// Monotonic time.
  [[nodiscard]] virtual TimePoint now() const = 0;
  /// Blocks (SystemClock) or advances virtual time (ManualClock) by `d`.
  virtual void sleepFor(Duration d) = 0;
  /// Wall-clock time for records (capture.json "time").
  [[nodiscard]] virtual std::chrono::system_clock::time_point wallNow() const = 0;
};

/// The real clocks; sleepFor() sleeps.
class SystemClock final : public Clock {
 public:
  [[nodiscard]] TimePoint now() const override;
  void sleepFor(Duration d) override;
  [[nodiscard]] std::chrono::system_clock::time_point wallNow() const override;
};

/// Virtual time starting at 0 (steady) and at `wall_epoch` (wall). sleepFor() advances both and
/// returns at once. Thread-safe.
class ManualClock final : public Clock {
 public:
  explicit ManualClock(
      std::chrono::system_clock::time_point wall_epoch =
          std::chrono::system_clock::time_point(std::chrono::seconds(1'800'000'000)));
  [[nodiscard]] TimePoint now() const override;
  void sleepFor(Duration d) override;
  [[nodiscard]] std::chrono::system_clock::time_point wallNow() const override;
  /// Same as sleepFor(): lets a test move time forward explicitly.
  void advance(Duration d) { sleepFor(d); }

 private:
  mutable std::mutex mutex_;
  Duration elapsed_{0};
  std::chrono::system_clock::time_point wall_epoch_;
};

/// "2026-12-13T10:04:05.123Z" (UTC, milliseconds).
[[nodiscard]] std::string formatUtc(std::chrono::system_clock::time_point t);

}  // namespace relcam::rig
