#pragma once
// The USB seam of the Maestro driver: control transfers on endpoint 0 of one device.
// Production: LibusbTransport (libusb-1.0). Tests and the simulator: FakeMaestro, which answers
// the same request bytes with the Maestro's own model.

#include <chrono>
#include <cstdint>
#include <expected>
#include <span>
#include <string>

namespace relcam::rig {

/// What went wrong in a transfer, in libusb's terms (the raw libusb code is kept in UsbError).
enum class UsbStatus {
  kNotFound,  ///< no matching device (LIBUSB_ERROR_NOT_FOUND): absent at open
  kNoDevice,  ///< the device went away (LIBUSB_ERROR_NO_DEVICE): unplugged
  kTimeout,   ///< the transfer timed out (LIBUSB_ERROR_TIMEOUT)
  kPipe,      ///< the device stalled the request (LIBUSB_ERROR_PIPE): unknown request
  kAccess,    ///< permission denied (LIBUSB_ERROR_ACCESS): see config/70-relcam.rules
  kBusy,      ///< another process holds it (LIBUSB_ERROR_BUSY)
  kIo,        ///< any other failure
};

struct UsbError {
  UsbStatus status = UsbStatus::kIo;
  int raw = 0;          ///< the libusb error code (negative), 0 for a fake
  std::string message;  ///< e.g. "LIBUSB_ERROR_NO_DEVICE"
};

template <class T>
using UsbResult = std::expected<T, UsbError>;

/// The 8-byte setup packet less wLength (which is the size of the data span).
struct ControlSetup {
  std::uint8_t request_type = 0;  ///< bmRequestType: 0x40 vendor OUT, 0xC0 vendor IN
  std::uint8_t request = 0;       ///< bRequest
  std::uint16_t value = 0;        ///< wValue
  std::uint16_t index = 0;        ///< wIndex

  friend bool operator==(const ControlSetup&, const ControlSetup&) = default;
  [[nodiscard]] bool isIn() const { return (request_type & 0x80) != 0; }
};

struct UsbDeviceInfo {
  std::uint16_t vendor_id = 0;
  std::uint16_t product_id = 0;
  std::string serial;  ///< iSerialNumber string descriptor
};

class UsbTransport {
 public:
  virtual ~UsbTransport() = default;
  /// Finds and opens the device (a no-op when already open).
  virtual UsbResult<UsbDeviceInfo> open() = 0;
  /// Releases the device; safe to call when closed.
  virtual void close() = 0;
  [[nodiscard]] virtual bool isOpen() const = 0;
  /// One control transfer. OUT: `data` is sent (may be empty). IN: up to data.size() bytes are
  /// read into `data`. Returns the number of bytes transferred.
  virtual UsbResult<std::size_t> control(const ControlSetup& setup, std::span<std::uint8_t> data,
                                         std::chrono::milliseconds timeout) = 0;
};

[[nodiscard]] const char* usbStatusName(UsbStatus s);

}  // namespace relcam::rig
