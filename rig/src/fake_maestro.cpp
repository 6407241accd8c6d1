#include "relcam/rig/fake_maestro.h"

#include <algorithm>

namespace relcam::rig {

using namespace maestro;

namespace {
UsbError usbErr(UsbStatus s, const char* name) { return UsbError{s, 0, name}; }
}  // namespace

FakeMaestro::FakeMaestro(Clock& clock, Model model, std::string serial)
    : clock_(clock), model_(model), serial_(std::move(serial)), t0_(clock.now()) {
  ch_.resize(static_cast<std::size_t>(modelInfo(model).channels));
  params_[kParamSerialTimeout] = 0;
}

UsbResult<UsbDeviceInfo> FakeMaestro::open() {
  std::scoped_lock lock(mutex_);
  if (!plugged_) return std::unexpected(usbErr(UsbStatus::kNotFound, "LIBUSB_ERROR_NOT_FOUND"));
  open_ = true;
  handle_dead_ = false;
  return UsbDeviceInfo{kVendorId, modelInfo(model_).product_id, serial_};
}

void FakeMaestro::close() {
  std::scoped_lock lock(mutex_);
  open_ = false;
  handle_dead_ = false;
}

bool FakeMaestro::isOpen() const {
  std::scoped_lock lock(mutex_);
  return open_;
}

void FakeMaestro::advanceLocked() {
  const auto elapsed = clock_.now() - t0_;
  const std::int64_t ticks = elapsed / std::chrono::milliseconds(Slew::kTickMs);
  const std::uint16_t timeout_ticks = params_[kParamSerialTimeout];
  while (ticks_done_ < ticks) {
    ++ticks_done_;
    if (plugged_ && timeout_ticks != 0 && !timeout_fired_ &&
        ticks_done_ - last_timer_reset_tick_ >= timeout_ticks) {
      // Dead-man switch: latch the error and send the servos to their error/home setting.
      errors_ |= kErrSerialTimeout;
      timeout_fired_ = true;
      for (std::size_t i = 0; i < ch_.size(); ++i) {
        ch_[i].target = params_[static_cast<std::uint8_t>(kParamServo0Home + 9 * i)];
      }
    }
    for (auto& c : ch_) {
      if (!c.stalled) c.slew.tick(c.target, c.speed, c.acceleration);
    }
  }
}

void FakeMaestro::resetRamLocked() {
  for (auto& c : ch_) c = Channel{};
  errors_ = 0;
  timeout_fired_ = false;
  last_timer_reset_tick_ = ticks_done_;
}

UsbResult<std::size_t> FakeMaestro::control(const ControlSetup& setup, std::span<std::uint8_t> data,
                                            std::chrono::milliseconds timeout) {
  (void)timeout;
  std::function<void(const ControlSetup&)> hook;
  {
    std::scoped_lock lock(mutex_);
    hook = hook_;
  }
  if (hook) hook(setup);
  std::scoped_lock lock(mutex_);
  advanceLocked();
  LoggedTransfer entry{setup, static_cast<std::uint16_t>(data.size()), UsbStatus::kIo, false};
  auto finish = [&](UsbResult<std::size_t> r) {
    entry.ok = r.has_value();
    if (!r) entry.result_status = r.error().status;
    log_.push_back(entry);
    return r;
  };
  if (!open_) return finish(std::unexpected(usbErr(UsbStatus::kIo, "device not open")));
  if (!plugged_ || handle_dead_) {
    return finish(std::unexpected(usbErr(UsbStatus::kNoDevice, "LIBUSB_ERROR_NO_DEVICE")));
  }
  if (fail_next_ > 0) {
    --fail_next_;
    return finish(std::unexpected(usbErr(fail_status_, fail_status_ == UsbStatus::kTimeout
                                                           ? "LIBUSB_ERROR_TIMEOUT"
                                                           : "LIBUSB_ERROR_IO")));
  }
  return finish(handleLocked(setup, data));
}

UsbResult<std::size_t> FakeMaestro::handleLocked(const ControlSetup& s,
                                                 std::span<std::uint8_t> data) {
  const auto stall = std::unexpected(usbErr(UsbStatus::kPipe, "LIBUSB_ERROR_PIPE"));
  const std::size_t n = ch_.size();
  auto resetTimer = [&] {
    last_timer_reset_tick_ = ticks_done_;
    timeout_fired_ = false;
  };
  if (s.request_type == kVendorOut) {
    if (!data.empty()) return stall;  // no Maestro OUT request carries data
    switch (s.request) {
      case kSetTarget:
        if (s.index >= n) return stall;
        ch_[s.index].target = s.value;
        resetTimer();
        return 0;
      case kSetServoVariable: {
        const std::uint16_t c = s.index & 0x7f;
        if (c >= n) return stall;
        if ((s.index & 0x80) != 0) {
          if (s.value > 255) return stall;
          ch_[c].acceleration = static_cast<std::uint8_t>(s.value);
        } else {
          ch_[c].speed = s.value;
        }
        resetTimer();
        return 0;
      }
      case kClearErrors:
        errors_ = 0;
        resetTimer();
        return 0;
      case kSetParameter: {
        const auto p = static_cast<std::uint8_t>(s.index & 0xff);
        const int bytes = s.index >> 8;
        if (bytes != 1 && bytes != 2) return stall;
        if (bytes == 1 && s.value > 255) return stall;
        params_[p] = s.value;
        ++eeprom_writes_;
        return 0;
      }
      case kReinitialize:
        // Applies the EEPROM settings; RAM speeds/accelerations return to their defaults.
        for (auto& c : ch_) {
          c.speed = 0;
          c.acceleration = 0;
        }
        resetTimer();
        return 0;
      default: return stall;
    }
  }
  if (s.request_type == kVendorIn) {
    switch (s.request) {
      case kGetVariables: {
        const std::size_t size =
            model_ == Model::kMicro6 ? kMicroVariablesSize : kMiniVariablesSize;
        std::vector<std::uint8_t> buf(size, 0);
        buf[kErrorsOffset] = static_cast<std::uint8_t>(errors_ & 0xff);
        buf[kErrorsOffset + 1] = static_cast<std::uint8_t>(errors_ >> 8);
        if (model_ == Model::kMicro6) {
          for (std::size_t i = 0; i < n; ++i) {
            encodeServo({ch_[i].slew.position(), ch_[i].target, ch_[i].speed, ch_[i].acceleration},
                        std::span<std::uint8_t, kServoRecordSize>(
                            &buf[kMicroServosOffset + i * kServoRecordSize], kServoRecordSize));
          }
        }
        const std::size_t len = std::min(size, data.size());
        std::copy_n(buf.begin(), len, data.begin());
        return len;
      }
      case kGetServoSettings: {
        if (model_ == Model::kMicro6) return stall;  // Mini only
        std::vector<std::uint8_t> buf(n * kServoRecordSize, 0);
        for (std::size_t i = 0; i < n; ++i) {
          encodeServo({ch_[i].slew.position(), ch_[i].target, ch_[i].speed, ch_[i].acceleration},
                      std::span<std::uint8_t, kServoRecordSize>(&buf[i * kServoRecordSize],
                                                                kServoRecordSize));
        }
        const std::size_t len = std::min(buf.size(), data.size());
        std::copy_n(buf.begin(), len, data.begin());
        return len;
      }
      case kGetParameter: {
        const auto p = static_cast<std::uint8_t>(s.index & 0xff);
        const std::uint16_t v = params_.contains(p) ? params_.at(p) : 0;
        const std::uint8_t bytes[2] = {static_cast<std::uint8_t>(v & 0xff),
                                       static_cast<std::uint8_t>(v >> 8)};
        const std::size_t len = std::min<std::size_t>(2, data.size());
        std::copy_n(bytes, len, data.begin());
        return len;
      }
      default: return stall;
    }
  }
  return stall;
}

void FakeMaestro::unplug() {
  std::scoped_lock lock(mutex_);
  advanceLocked();
  plugged_ = false;
  if (open_) handle_dead_ = true;
}

void FakeMaestro::replug(bool power_cycled) {
  std::scoped_lock lock(mutex_);
  advanceLocked();
  plugged_ = true;
  if (power_cycled) resetRamLocked();
}

void FakeMaestro::failNextTransfers(int n, UsbStatus status) {
  std::scoped_lock lock(mutex_);
  fail_next_ = n;
  fail_status_ = status;
}

void FakeMaestro::stallChannel(int channel, bool stalled) {
  std::scoped_lock lock(mutex_);
  advanceLocked();
  ch_.at(static_cast<std::size_t>(channel)).stalled = stalled;
}

void FakeMaestro::latchErrors(std::uint16_t bits) {
  std::scoped_lock lock(mutex_);
  errors_ |= bits;
}

void FakeMaestro::setTransferHook(std::function<void(const ControlSetup&)> hook) {
  std::scoped_lock lock(mutex_);
  hook_ = std::move(hook);
}

std::vector<FakeMaestro::LoggedTransfer> FakeMaestro::log() const {
  std::scoped_lock lock(mutex_);
  return log_;
}

void FakeMaestro::clearLog() {
  std::scoped_lock lock(mutex_);
  log_.clear();
}

ServoStatus FakeMaestro::servo(int channel) {
  std::scoped_lock lock(mutex_);
  advanceLocked();
  const auto& c = ch_.at(static_cast<std::size_t>(channel));
  return {c.slew.position(), c.target, c.speed, c.acceleration};
}

std::uint16_t FakeMaestro::errors() {
  std::scoped_lock lock(mutex_);
  advanceLocked();
  return errors_;
}

std::uint16_t FakeMaestro::parameter(std::uint8_t p) const {
  std::scoped_lock lock(mutex_);
  return params_.contains(p) ? params_.at(p) : 0;
}

int FakeMaestro::eepromWrites() const {
  std::scoped_lock lock(mutex_);
  return eeprom_writes_;
}

int FakeMaestro::channels() const { return static_cast<int>(ch_.size()); }

void FakeMaestro::setHome(int channel, std::uint16_t qus) {
  std::scoped_lock lock(mutex_);
  params_[static_cast<std::uint8_t>(kParamServo0Home + 9 * channel)] = qus;
}

}  // namespace relcam::rig
