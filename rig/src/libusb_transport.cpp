#include "relcam/rig/libusb_transport.h"

#include <fmt/format.h>
#include <libusb.h>

#include <algorithm>

#include "relcam/rig/maestro_protocol.h"

namespace relcam::rig {

UsbError libusbError(int code) {
  UsbStatus s = UsbStatus::kIo;
  switch (code) {
    case LIBUSB_ERROR_NOT_FOUND: s = UsbStatus::kNotFound; break;
    case LIBUSB_ERROR_NO_DEVICE: s = UsbStatus::kNoDevice; break;
    case LIBUSB_ERROR_TIMEOUT: s = UsbStatus::kTimeout; break;
    case LIBUSB_ERROR_PIPE: s = UsbStatus::kPipe; break;
    case LIBUSB_ERROR_ACCESS: s = UsbStatus::kAccess; break;
    case LIBUSB_ERROR_BUSY: s = UsbStatus::kBusy; break;
    default: s = UsbStatus::kIo; break;
  }
  return UsbError{s, code, libusb_error_name(code)};
}

LibusbTransport::LibusbTransport(std::string serial, std::vector<std::uint16_t> product_ids)
    : serial_(std::move(serial)), product_ids_(std::move(product_ids)) {
  if (product_ids_.empty()) {
    for (const auto& m : maestro::kModels) product_ids_.push_back(m.product_id);
  }
}

LibusbTransport::~LibusbTransport() {
  close();
  if (ctx_ != nullptr) libusb_exit(ctx_);
}

UsbResult<UsbDeviceInfo> LibusbTransport::open() {
  if (handle_ != nullptr) return info_;
  if (ctx_ == nullptr) {
    if (int r = libusb_init(&ctx_); r != 0) {
      ctx_ = nullptr;
      return std::unexpected(libusbError(r));
    }
  }
  libusb_device** list = nullptr;
  const ssize_t n = libusb_get_device_list(ctx_, &list);
  if (n < 0) return std::unexpected(libusbError(static_cast<int>(n)));
  std::vector<std::string> others;
  int open_error = 0;
  for (ssize_t i = 0; i < n && handle_ == nullptr; ++i) {
    libusb_device_descriptor d{};
    if (libusb_get_device_descriptor(list[i], &d) != 0) continue;
    if (d.idVendor != maestro::kVendorId ||
        std::find(product_ids_.begin(), product_ids_.end(), d.idProduct) == product_ids_.end()) {
      continue;
    }
    libusb_device_handle* h = nullptr;
    if (int r = libusb_open(list[i], &h); r != 0) {
      open_error = r;
      continue;
    }
    unsigned char buf[128] = {};
    std::string serial;
    if (d.iSerialNumber != 0) {
      const int len = libusb_get_string_descriptor_ascii(h, d.iSerialNumber, buf, sizeof buf);
      if (len > 0) serial.assign(reinterpret_cast<const char*>(buf), static_cast<std::size_t>(len));
    }
    if (!serial_.empty() && serial != serial_) {
      others.push_back(serial);
      libusb_close(h);
      continue;
    }
    handle_ = h;
    info_ = UsbDeviceInfo{d.idVendor, d.idProduct, serial};
  }
  libusb_free_device_list(list, 1);
  if (handle_ != nullptr) return info_;
  if (open_error != 0 && others.empty()) return std::unexpected(libusbError(open_error));
  UsbError e = libusbError(LIBUSB_ERROR_NOT_FOUND);
  e.message = serial_.empty()
                  ? std::string("no Maestro attached")
                  : fmt::format("no Maestro with serial number {} (found: {})", serial_,
                                others.empty() ? std::string("none")
                                               : fmt::format("{}", fmt::join(others, ", ")));
  return std::unexpected(e);
}

void LibusbTransport::close() {
  if (handle_ != nullptr) {
    libusb_close(handle_);
    handle_ = nullptr;
  }
}

UsbResult<std::size_t> LibusbTransport::control(const ControlSetup& setup,
                                                std::span<std::uint8_t> data,
                                                std::chrono::milliseconds timeout) {
  if (handle_ == nullptr) return std::unexpected(UsbError{UsbStatus::kIo, 0, "device not open"});
  if (data.size() > 0xffff) {
    return std::unexpected(UsbError{UsbStatus::kIo, 0, "control transfer longer than 65535"});
  }
  const int r = libusb_control_transfer(
      handle_, setup.request_type, setup.request, setup.value, setup.index, data.data(),
      static_cast<std::uint16_t>(data.size()), static_cast<unsigned int>(timeout.count()));
  if (r < 0) return std::unexpected(libusbError(r));
  return static_cast<std::size_t>(r);
}

}  // namespace relcam::rig
