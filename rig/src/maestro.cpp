#include "relcam/rig/maestro.h"

#include <fmt/format.h>

#include <array>
#include <cerrno>

namespace relcam::rig {

using namespace maestro;

const char* usbStatusName(UsbStatus s) {
  switch (s) {
    case UsbStatus::kNotFound: return "not found";
    case UsbStatus::kNoDevice: return "no device (unplugged)";
    case UsbStatus::kTimeout: return "timeout";
    case UsbStatus::kPipe: return "request stalled";
    case UsbStatus::kAccess: return "access denied";
    case UsbStatus::kBusy: return "busy";
    case UsbStatus::kIo: return "I/O error";
  }
  return "error";
}

Error usbToError(const UsbError& e, std::string_view label, std::string_view what) {
  int err = EIO;
  std::string hint;
  switch (e.status) {
    case UsbStatus::kNotFound:
      err = ENOENT;
      hint = "; is it plugged in?";
      break;
    case UsbStatus::kNoDevice:
      err = ENODEV;
      hint = "; the device was unplugged, it is reopened on the next command";
      break;
    case UsbStatus::kTimeout: err = ETIMEDOUT; break;
    case UsbStatus::kPipe: err = EPIPE; break;
    case UsbStatus::kAccess:
      err = EACCES;
      hint = "; install config/70-relcam.rules and join group plugdev";
      break;
    case UsbStatus::kBusy: err = EBUSY; break;
    case UsbStatus::kIo: err = EIO; break;
  }
  std::string msg = fmt::format("{}: {} failed: {}", label, what, usbStatusName(e.status));
  if (!e.message.empty()) msg += fmt::format(" ({})", e.message);
  msg += hint;
  return Error{ErrorCode::kIo, std::move(msg), err};
}

Maestro::Maestro(UsbTransport& transport, MaestroOptions options)
    : transport_(transport), options_(std::move(options)), label_(options_.label) {}

Expected<void> Maestro::connect() {
  if (connected()) return {};
  auto info = transport_.open();
  if (!info) return std::unexpected(usbToError(info.error(), label_, "open"));
  const auto m = modelFromProductId(info->product_id);
  if (info->vendor_id != kVendorId || !m) {
    transport_.close();
    return fail(ErrorCode::kUnsupported,
                fmt::format("{}: USB device {:04x}:{:04x} is not a Maestro servo controller",
                            label_, info->vendor_id, info->product_id));
  }
  model_ = m->model;
  if (!info->serial.empty()) label_ = fmt::format("{} {}", options_.label, info->serial);
  ++open_count_;
  if (auto r = applySettings(); !r) {
    disconnect();  // the next operation retries the whole setup
    return r;
  }
  return {};
}

void Maestro::disconnect() {
  transport_.close();
  model_.reset();
}

Expected<void> Maestro::applySettings() {
  if (options_.serial_timeout_ms) {
    const std::uint32_t ms = *options_.serial_timeout_ms;
    if (ms % 10 != 0 || ms / 10 > 0xffff) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("{}: serial timeout {} ms is not a multiple of 10 ms up to 655350",
                              label_, ms));
    }
    const auto want = static_cast<std::uint16_t>(ms / 10);
    auto have = getParameter(kParamSerialTimeout, 2);
    if (!have) return std::unexpected(have.error());
    if (*have != want) {  // EEPROM write only when it changes
      if (auto r = setParameter(kParamSerialTimeout, want, 2); !r) return r;
      std::array<std::uint8_t, 0> none{};
      if (auto r = transfer({kVendorOut, kReinitialize, 0, 0}, none, "reinitialize"); !r) {
        return std::unexpected(r.error());
      }
    }
  }
  for (const auto& [ch, s] : options_.channels) {
    if (auto r = setSpeed(ch, s.speed); !r) return r;
    if (auto r = setAcceleration(ch, s.acceleration); !r) return r;
  }
  return {};
}

Expected<std::size_t> Maestro::transfer(const ControlSetup& setup, std::span<std::uint8_t> data,
                                        const char* what) {
  auto r = transport_.control(setup, data, options_.transfer_timeout);
  if (!r) {
    if (r.error().status == UsbStatus::kNoDevice) disconnect();
    return std::unexpected(usbToError(r.error(), label_, what));
  }
  return *r;
}

Expected<void> Maestro::ensureConnected() { return connect(); }

Expected<void> Maestro::checkChannel(int channel) const {
  const int n = model_ ? modelInfo(*model_).channels : 0;
  if (channel < 0 || channel >= n) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("{}: channel {} does not exist on a {} (0..{})", label_, channel,
                            model_ ? modelInfo(*model_).name : "Maestro", n - 1));
  }
  return {};
}

Expected<void> Maestro::setTarget(int channel, std::uint16_t target_qus) {
  if (auto r = ensureConnected(); !r) return r;
  if (auto r = checkChannel(channel); !r) return r;
  std::array<std::uint8_t, 0> none{};
  auto r = transfer({kVendorOut, kSetTarget, target_qus, static_cast<std::uint16_t>(channel)}, none,
                    "set target");
  if (!r) return std::unexpected(r.error());
  return {};
}

Expected<void> Maestro::setSpeed(int channel, std::uint16_t speed) {
  if (auto r = checkChannel(channel); !r) return r;
  std::array<std::uint8_t, 0> none{};
  auto r = transfer({kVendorOut, kSetServoVariable, speed, static_cast<std::uint16_t>(channel)},
                    none, "set speed");
  if (!r) return std::unexpected(r.error());
  options_.channels[channel].speed = speed;
  return {};
}

Expected<void> Maestro::setAcceleration(int channel, std::uint8_t acceleration) {
  if (auto r = checkChannel(channel); !r) return r;
  std::array<std::uint8_t, 0> none{};
  auto r = transfer(
      {kVendorOut, kSetServoVariable, acceleration, static_cast<std::uint16_t>(channel | 0x80)},
      none, "set acceleration");
  if (!r) return std::unexpected(r.error());
  options_.channels[channel].acceleration = acceleration;
  return {};
}

Expected<Variables> Maestro::readVariables() {
  if (auto r = ensureConnected(); !r) return std::unexpected(r.error());
  const ModelInfo& info = modelInfo(*model_);
  const auto n = static_cast<std::size_t>(info.channels);
  Variables v;
  v.servos.resize(n);
  auto u16 = [](const std::uint8_t* p) {
    return static_cast<std::uint16_t>(p[0] | (static_cast<unsigned>(p[1]) << 8));
  };
  if (info.model == Model::kMicro6) {
    std::array<std::uint8_t, kMicroVariablesSize> buf{};
    auto r = transfer({kVendorIn, kGetVariables, 0, 0}, buf, "get variables");
    if (!r) return std::unexpected(r.error());
    if (*r != buf.size()) {
      return fail(
          ErrorCode::kIo,
          fmt::format("{}: get variables returned {} bytes, expected {}", label_, *r, buf.size()),
          EIO);
    }
    v.errors = u16(&buf[kErrorsOffset]);
    for (std::size_t i = 0; i < n; ++i) {
      v.servos[i] = decodeServo(std::span<const std::uint8_t, kServoRecordSize>(
          &buf[kMicroServosOffset + i * kServoRecordSize], kServoRecordSize));
    }
    return v;
  }
  std::array<std::uint8_t, kMiniVariablesSize> head{};
  auto r = transfer({kVendorIn, kGetVariables, 0, 0}, head, "get variables");
  if (!r) return std::unexpected(r.error());
  if (*r != head.size()) {
    return fail(
        ErrorCode::kIo,
        fmt::format("{}: get variables returned {} bytes, expected {}", label_, *r, head.size()),
        EIO);
  }
  v.errors = u16(&head[kErrorsOffset]);
  std::vector<std::uint8_t> servos(n * kServoRecordSize);
  auto s = transfer({kVendorIn, kGetServoSettings, 0, 0}, servos, "get servo settings");
  if (!s) return std::unexpected(s.error());
  if (*s != servos.size()) {
    return fail(ErrorCode::kIo,
                fmt::format("{}: get servo settings returned {} bytes, expected {}", label_, *s,
                            servos.size()),
                EIO);
  }
  for (std::size_t i = 0; i < n; ++i) {
    v.servos[i] = decodeServo(std::span<const std::uint8_t, kServoRecordSize>(
        &servos[i * kServoRecordSize], kServoRecordSize));
  }
  return v;
}

Expected<void> Maestro::clearErrors() {
  if (auto r = ensureConnected(); !r) return r;
  std::array<std::uint8_t, 0> none{};
  auto r = transfer({kVendorOut, kClearErrors, 0, 0}, none, "clear errors");
  if (!r) return std::unexpected(r.error());
  return {};
}

Expected<void> Maestro::heartbeat() {
  if (auto r = ensureConnected(); !r) return r;
  int ch = 0;
  std::uint16_t speed = 0;
  if (!options_.channels.empty()) {
    ch = options_.channels.begin()->first;
    speed = options_.channels.begin()->second.speed;
  }
  return setSpeed(ch, speed);
}

Expected<std::uint16_t> Maestro::getParameter(std::uint8_t parameter, int bytes) {
  if (!transport_.isOpen()) {
    if (auto r = ensureConnected(); !r) return std::unexpected(r.error());
  }
  if (bytes != 1 && bytes != 2) {
    return fail(ErrorCode::kInvalidArgument, "Maestro parameters are 1 or 2 bytes");
  }
  std::array<std::uint8_t, 2> buf{};
  auto r = transfer({kVendorIn, kGetParameter, 0, parameter},
                    std::span<std::uint8_t>(buf.data(), static_cast<std::size_t>(bytes)),
                    "get parameter");
  if (!r) return std::unexpected(r.error());
  if (*r != static_cast<std::size_t>(bytes)) {
    return fail(ErrorCode::kIo, fmt::format("{}: short parameter read", label_), EIO);
  }
  return static_cast<std::uint16_t>(bytes == 1 ? buf[0] : (buf[0] | (buf[1] << 8)));
}

Expected<void> Maestro::setParameter(std::uint8_t parameter, std::uint16_t value, int bytes) {
  if (bytes != 1 && bytes != 2) {
    return fail(ErrorCode::kInvalidArgument, "Maestro parameters are 1 or 2 bytes");
  }
  std::array<std::uint8_t, 0> none{};
  auto r = transfer(
      {kVendorOut, kSetParameter, value, static_cast<std::uint16_t>((bytes << 8) | parameter)},
      none, "set parameter");
  if (!r) return std::unexpected(r.error());
  return {};
}

}  // namespace relcam::rig
