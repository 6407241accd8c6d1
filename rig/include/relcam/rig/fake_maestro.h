#pragma once
// A Maestro in software behind UsbTransport: it decodes the same control-transfer bytes as the
// firmware (shared/hardware.md section 1), runs the slewing model in 10 ms ticks on an injected
// Clock, keeps the error register latched until CLEAR_ERRORS, implements the serial-timeout
// dead-man switch, and answers unknown requests with a stall, as the device does.
// Fault injection: unplug/replug (optionally power-cycled), absent at start, transfer timeouts,
// a stalled channel, latched error bits. Every transfer is logged for byte-level assertions.
// The sim mount runs on it, so the simulator exercises the real driver code.

#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "relcam/rig/clock.h"
#include "relcam/rig/maestro_protocol.h"
#include "relcam/rig/transport.h"

namespace relcam::rig {

class FakeMaestro final : public UsbTransport {
 public:
  struct LoggedTransfer {
    ControlSetup setup;
    std::uint16_t length = 0;  ///< wLength
    UsbStatus result_status = UsbStatus::kIo;
    bool ok = false;
  };

  FakeMaestro(Clock& clock, maestro::Model model, std::string serial = "00000000");

  // UsbTransport
  UsbResult<UsbDeviceInfo> open() override;
  void close() override;
  [[nodiscard]] bool isOpen() const override;
  UsbResult<std::size_t> control(const ControlSetup& setup, std::span<std::uint8_t> data,
                                 std::chrono::milliseconds timeout) override;

  // Faults
  /// Pulls the cable: the open handle fails with kNoDevice, open() with kNotFound.
  void unplug();
  /// Plugs it back. With `power_cycled` the RAM state resets: speeds and accelerations return
  /// to their defaults (0), positions to 0 (unknown), errors clear.
  void replug(bool power_cycled);
  /// The next `n` transfers time out (not executed).
  void failNextTransfers(int n, UsbStatus status = UsbStatus::kTimeout);
  /// A stalled channel keeps its position (its target still changes).
  void stallChannel(int channel, bool stalled);
  /// ORs bits into the error register.
  void latchErrors(std::uint16_t bits);
  /// Called before every transfer is handled (tests trigger faults mid-move from here).
  void setTransferHook(std::function<void(const ControlSetup&)> hook);

  // Inspection
  [[nodiscard]] std::vector<LoggedTransfer> log() const;
  void clearLog();
  [[nodiscard]] maestro::ServoStatus servo(int channel);
  [[nodiscard]] std::uint16_t errors();
  [[nodiscard]] std::uint16_t parameter(std::uint8_t p) const;
  [[nodiscard]] int eepromWrites() const;
  [[nodiscard]] int channels() const;
  /// Sets a channel's home/error position in qus (EEPROM SERVO0_HOME + 9 ch); 0 = pulses off.
  void setHome(int channel, std::uint16_t qus);

 private:
  struct Channel {
    std::uint16_t target = 0;
    std::uint16_t speed = 0;
    std::uint8_t acceleration = 0;
    maestro::Slew slew;
    bool stalled = false;
  };

  void advanceLocked();
  void resetRamLocked();
  UsbResult<std::size_t> handleLocked(const ControlSetup& s, std::span<std::uint8_t> data);

  Clock& clock_;
  maestro::Model model_;
  std::string serial_;
  mutable std::mutex mutex_;
  std::vector<Channel> ch_;
  std::uint16_t errors_ = 0;
  std::map<std::uint8_t, std::uint16_t> params_;
  int eeprom_writes_ = 0;
  bool plugged_ = true;
  bool open_ = false;
  bool handle_dead_ = false;  ///< the handle predates an unplug
  int fail_next_ = 0;
  UsbStatus fail_status_ = UsbStatus::kTimeout;
  Clock::TimePoint t0_;
  std::int64_t ticks_done_ = 0;
  std::int64_t last_timer_reset_tick_ = 0;
  bool timeout_fired_ = false;
  std::function<void(const ControlSetup&)> hook_;
  std::vector<LoggedTransfer> log_;
};

}  // namespace relcam::rig
