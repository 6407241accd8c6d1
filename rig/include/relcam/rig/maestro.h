#pragma once
// The Maestro driver: the native USB protocol over a UsbTransport.
//
// Reconnection: a transfer that fails with "no device" closes the transport and fails the
// operation in flight with a clear error (kIo, errno ENODEV). The next operation reopens the
// device and re-applies every channel's speed and acceleration (the Maestro forgets USB-set
// values at power-up and they override the EEPROM defaults), so a replugged controller comes
// back configured.

#include <chrono>
#include <cstdint>
#include <map>
#include <optional>
#include <string>

#include "relcam/common/error.h"
#include "relcam/rig/maestro_protocol.h"
#include "relcam/rig/transport.h"

namespace relcam::rig {

struct MaestroChannelSettings {
  std::uint16_t speed = 0;        ///< qus per 10 ms, 0 = unlimited
  std::uint8_t acceleration = 0;  ///< qus per 10 ms per 80 ms, 0 = unlimited
};

struct MaestroOptions {
  std::string label = "maestro";  ///< names the device in messages (e.g. its serial number)
  std::chrono::milliseconds transfer_timeout{5000};  ///< as the official Linux tools use
  /// Channel settings re-applied after every (re)open.
  std::map<int, MaestroChannelSettings> channels;
  /// Serial-timeout dead-man switch in ms (multiple of 10, up to 655350): when set, the
  /// driver writes it to the EEPROM once if it differs (then REINITIALIZE) and the caller must
  /// call heartbeat() more often than that; a hung daemon lets the Maestro latch "serial
  /// timeout" and send the servos to their error/home positions. nullopt leaves it as is.
  std::optional<std::uint32_t> serial_timeout_ms;
};

class Maestro {
 public:
  Maestro(UsbTransport& transport, MaestroOptions options);

  /// Opens the device if needed, identifies the model, applies the serial timeout and the
  /// channel settings. Idempotent.
  Expected<void> connect();
  [[nodiscard]] bool connected() const { return transport_.isOpen() && model_.has_value(); }
  /// Closes the transport (the next operation reopens it).
  void disconnect();
  /// Times connect() has (re)opened the device.
  [[nodiscard]] int openCount() const { return open_count_; }
  [[nodiscard]] std::optional<maestro::Model> model() const { return model_; }

  Expected<void> setTarget(int channel, std::uint16_t target_qus);
  Expected<void> setSpeed(int channel, std::uint16_t speed);
  Expected<void> setAcceleration(int channel, std::uint8_t acceleration);
  /// Error register and every servo's position, target, speed and acceleration.
  Expected<maestro::Variables> readVariables();
  Expected<void> clearErrors();
  /// Restarts the serial-timeout timer without changing anything (re-sends channel 0's speed,
  /// or the first configured channel's).
  Expected<void> heartbeat();

  Expected<std::uint16_t> getParameter(std::uint8_t parameter, int bytes);
  Expected<void> setParameter(std::uint8_t parameter, std::uint16_t value, int bytes);

 private:
  Expected<std::size_t> transfer(const ControlSetup& setup, std::span<std::uint8_t> data,
                                 const char* what);
  Expected<void> ensureConnected();
  Expected<void> checkChannel(int channel) const;
  Expected<void> applySettings();

  UsbTransport& transport_;
  MaestroOptions options_;
  std::optional<maestro::Model> model_;
  std::string label_;
  int open_count_ = 0;
};

/// Converts a transport failure into a relcam error naming the device and the operation.
[[nodiscard]] Error usbToError(const UsbError& e, std::string_view label, std::string_view what);

}  // namespace relcam::rig
