#pragma once
// UsbTransport over libusb-1.0: finds a Pololu Maestro (VID 0x1ffb, Micro 6 / Mini 12, 18, 24)
// by its serial-number string, opens it without claiming an interface (as Pololu's own Linux
// tools do; control transfers on endpoint 0 need no claim), and runs control transfers.
// A transfer failing with LIBUSB_ERROR_NO_DEVICE leaves the handle to be closed by the driver;
// open() then enumerates afresh, so a replugged controller (new device number) is found again.

#include <cstdint>
#include <string>
#include <vector>

#include "relcam/rig/transport.h"

struct libusb_context;
struct libusb_device_handle;

namespace relcam::rig {

class LibusbTransport final : public UsbTransport {
 public:
  /// `serial`: the iSerialNumber to match, empty for "the only Maestro attached".
  explicit LibusbTransport(std::string serial, std::vector<std::uint16_t> product_ids = {});
  ~LibusbTransport() override;
  LibusbTransport(const LibusbTransport&) = delete;
  LibusbTransport& operator=(const LibusbTransport&) = delete;

  UsbResult<UsbDeviceInfo> open() override;
  void close() override;
  [[nodiscard]] bool isOpen() const override { return handle_ != nullptr; }
  UsbResult<std::size_t> control(const ControlSetup& setup, std::span<std::uint8_t> data,
                                 std::chrono::milliseconds timeout) override;

 private:
  std::string serial_;
  std::vector<std::uint16_t> product_ids_;
  libusb_context* ctx_ = nullptr;
  libusb_device_handle* handle_ = nullptr;
  UsbDeviceInfo info_;
};

/// Maps a libusb error code to UsbError (status, raw code, libusb_error_name).
[[nodiscard]] UsbError libusbError(int code);

}  // namespace relcam::rig
