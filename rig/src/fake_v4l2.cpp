#include "relcam/rig/fake_v4l2.h"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

namespace relcam::rig {

namespace {
constexpr off_t kOffsetStride = 1 << 24;  ///< QUERYBUF m.offset = index * stride

std::vector<std::uint8_t> defaultFrame(std::uint64_t seq, const FakeV4l2Device::Mode& m) {
  const auto level = static_cast<std::uint8_t>(seq % 200 + 20);
  if (m.pixelformat == V4L2_PIX_FMT_YUYV) {
    std::vector<std::uint8_t> out(static_cast<std::size_t>(m.width) * m.height * 2);
    for (std::size_t i = 0; i < out.size(); i += 2) {
      out[i] = level;    // Y
      out[i + 1] = 128;  // U or V: grey
    }
    return out;
  }
  cv::Mat img(static_cast<int>(m.height), static_cast<int>(m.width), CV_8UC3,
              cv::Scalar(level, level / 2, 255 - level));
  std::vector<std::uint8_t> jpeg;
  cv::imencode(".jpg", img, jpeg);
  return jpeg;
}
}  // namespace

FakeV4l2Device::FakeV4l2Device(Clock& clock, std::string path, std::vector<Mode> modes,
                               Clock::Duration frame_interval)
    : clock_(clock),
      path_(std::move(path)),
      modes_(std::move(modes)),
      interval_(frame_interval),
      generator_(defaultFrame),
      mode_(modes_.front()) {
  controls_[V4L2_CID_EXPOSURE_AUTO] = {V4L2_EXPOSURE_APERTURE_PRIORITY, 0, 3};
  controls_[V4L2_CID_EXPOSURE_AUTO_PRIORITY] = {1, 0, 1};
  controls_[V4L2_CID_EXPOSURE_ABSOLUTE] = {156, 3, 2047};  // 100 us units
  controls_[V4L2_CID_AUTO_WHITE_BALANCE] = {1, 0, 1};
  controls_[V4L2_CID_WHITE_BALANCE_TEMPERATURE] = {4000, 2000, 6500};
  controls_[V4L2_CID_GAIN] = {0, 0, 255};
}

int FakeV4l2Device::open(const char* path, int flags) {
  (void)flags;
  std::scoped_lock lock(mutex_);
  if (!plugged_ || path_ != path) return -ENOENT;
  const int fd = next_fd_++;
  fds_.insert(fd);
  ++opens_;
  return fd;
}

int FakeV4l2Device::close(int fd) {
  std::scoped_lock lock(mutex_);
  if (fds_.erase(fd) == 0) return -EBADF;
  if (fds_.empty()) {  // last close releases the queue, as the kernel does
    streaming_ = false;
    buffers_.clear();
    done_order_.clear();
  }
  return 0;
}

void FakeV4l2Device::pumpLocked() {
  if (!streaming_ || stalled_) return;
  const auto now = clock_.now();
  // Frame k is exposed from stream_start + k * interval and ready one interval later.
  while (stream_start_ + static_cast<long>(next_frame_ + 1) * interval_ <= now) {
    const std::uint64_t seq = next_frame_++;
    auto it = std::find_if(buffers_.begin(), buffers_.end(),
                           [](const Buffer& b) { return b.queued && !b.done; });
    if (it == buffers_.end()) continue;  // no buffer queued: the frame is lost
    Buffer& b = *it;
    std::vector<std::uint8_t> bytes = frameBytesLocked(seq);
    b.flags = V4L2_BUF_FLAG_MAPPED | V4L2_BUF_FLAG_DONE | V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC |
              V4L2_BUF_FLAG_TSTAMP_SRC_SOE;
    if (corrupt_left_ > 0) {
      --corrupt_left_;
      switch (corruption_) {
        case Corruption::kErrorFlag: b.flags |= V4L2_BUF_FLAG_ERROR; break;
        case Corruption::kEmpty: bytes.clear(); break;
        case Corruption::kTruncated: bytes.resize(bytes.size() / 2); break;
      }
    }
    const std::size_t n = std::min(bytes.size(), b.data.size());
    std::copy_n(bytes.begin(), n, b.data.begin());
    b.bytesused = static_cast<std::uint32_t>(n);
    b.sequence = static_cast<std::uint32_t>(seq);
    b.timestamp = stream_start_ + static_cast<long>(seq) * interval_;
    b.done = true;
    done_order_.push_back(static_cast<std::size_t>(it - buffers_.begin()));
  }
}

std::vector<std::uint8_t> FakeV4l2Device::frameBytesLocked(std::uint64_t seq) {
  return generator_(seq, mode_);
}

Clock::TimePoint FakeV4l2Device::nextFrameEndLocked() const {
  return stream_start_ + static_cast<long>(next_frame_ + 1) * interval_;
}

int FakeV4l2Device::ioctl(int fd, unsigned long request, void* arg) {
  std::scoped_lock lock(mutex_);
  if (!fds_.contains(fd)) return -EBADF;
  if (!plugged_) return -ENODEV;
  pumpLocked();
  return ioctlLocked(request, arg);
}

int FakeV4l2Device::ioctlLocked(unsigned long request, void* arg) {
  switch (request) {
    case VIDIOC_QUERYCAP: {
      auto* c = static_cast<v4l2_capability*>(arg);
      std::memset(c, 0, sizeof *c);
      std::strncpy(reinterpret_cast<char*>(c->driver), "uvcvideo", sizeof c->driver - 1);
      std::strncpy(reinterpret_cast<char*>(c->card), "Fake UVC Camera", sizeof c->card - 1);
      c->device_caps = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
      c->capabilities = c->device_caps | V4L2_CAP_META_CAPTURE | V4L2_CAP_DEVICE_CAPS;
      return 0;
    }
    case VIDIOC_S_FMT:
    case VIDIOC_G_FMT: {
      auto* f = static_cast<v4l2_format*>(arg);
      if (f->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return -EINVAL;
      if (request == VIDIOC_S_FMT) {
        if (streaming_ || !buffers_.empty()) return -EBUSY;
        // Nearest supported mode: same pixel format and size, else the first of the format,
        // else the first mode (drivers adjust rather than fail).
        const Mode* pick = &modes_.front();
        for (const auto& m : modes_) {
          if (m.pixelformat == f->fmt.pix.pixelformat) {
            if (pick->pixelformat != f->fmt.pix.pixelformat) pick = &m;
            if (m.width == f->fmt.pix.width && m.height == f->fmt.pix.height) {
              pick = &m;
              break;
            }
          }
        }
        mode_ = *pick;
      }
      f->fmt.pix.pixelformat = mode_.pixelformat;
      f->fmt.pix.width = mode_.width;
      f->fmt.pix.height = mode_.height;
      f->fmt.pix.field = V4L2_FIELD_NONE;
      f->fmt.pix.bytesperline = mode_.pixelformat == V4L2_PIX_FMT_YUYV ? mode_.width * 2 : 0;
      f->fmt.pix.sizeimage = mode_.width * mode_.height * 2;
      return 0;
    }
    case VIDIOC_S_CTRL:
    case VIDIOC_G_CTRL: {
      auto* c = static_cast<v4l2_control*>(arg);
      auto it = controls_.find(c->id);
      if (it == controls_.end()) return -EINVAL;
      if (request == VIDIOC_G_CTRL) {
        c->value = it->second.value;
        return 0;
      }
      control_log_.push_back(c->id);
      if (c->value < it->second.min || c->value > it->second.max) return -ERANGE;
      if (c->id == V4L2_CID_EXPOSURE_AUTO && c->value != V4L2_EXPOSURE_MANUAL &&
          c->value != V4L2_EXPOSURE_APERTURE_PRIORITY) {
        return -EINVAL;  // UVC offers manual (1) and aperture priority (3) only
      }
      if (c->id == V4L2_CID_EXPOSURE_ABSOLUTE &&
          controls_[V4L2_CID_EXPOSURE_AUTO].value != V4L2_EXPOSURE_MANUAL) {
        return -EACCES;
      }
      if (c->id == V4L2_CID_WHITE_BALANCE_TEMPERATURE &&
          controls_[V4L2_CID_AUTO_WHITE_BALANCE].value != 0) {
        return -EACCES;
      }
      it->second.value = c->value;
      return 0;
    }
    case VIDIOC_REQBUFS: {
      auto* r = static_cast<v4l2_requestbuffers*>(arg);
      if (r->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || r->memory != V4L2_MEMORY_MMAP) return -EINVAL;
      if (streaming_) return -EBUSY;
      buffers_.clear();
      done_order_.clear();
      r->count = std::min<std::uint32_t>(r->count, 8);
      buffers_.resize(r->count);
      for (auto& b : buffers_)
        b.data.resize(static_cast<std::size_t>(mode_.width) * mode_.height * 2);
      return 0;
    }
    case VIDIOC_QUERYBUF:
    case VIDIOC_QBUF:
    case VIDIOC_DQBUF: {
      auto* b = static_cast<v4l2_buffer*>(arg);
      if (b->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || b->memory != V4L2_MEMORY_MMAP) return -EINVAL;
      if (request == VIDIOC_DQBUF) {
        if (!streaming_) return -EINVAL;
        if (done_order_.empty()) return -EAGAIN;  // non-blocking descriptor
        const std::size_t i = done_order_.front();
        done_order_.erase(done_order_.begin());
        Buffer& buf = buffers_[i];
        buf.queued = buf.done = false;
        b->index = static_cast<std::uint32_t>(i);
        b->bytesused = buf.bytesused;
        b->flags = buf.flags & ~V4L2_BUF_FLAG_DONE;
        b->sequence = buf.sequence;
        b->field = V4L2_FIELD_NONE;
        const auto ns = buf.timestamp.time_since_epoch().count();
        b->timestamp.tv_sec = ns / 1'000'000'000;
        b->timestamp.tv_usec = (ns % 1'000'000'000) / 1000;
        b->length = static_cast<std::uint32_t>(buf.data.size());
        b->m.offset = static_cast<std::uint32_t>(i * kOffsetStride);
        return 0;
      }
      if (b->index >= buffers_.size()) return -EINVAL;
      Buffer& buf = buffers_[b->index];
      if (request == VIDIOC_QUERYBUF) {
        b->length = static_cast<std::uint32_t>(buf.data.size());
        b->m.offset = static_cast<std::uint32_t>(b->index * kOffsetStride);
        b->flags = V4L2_BUF_FLAG_MAPPED | (buf.queued ? V4L2_BUF_FLAG_QUEUED : 0u);
        return 0;
      }
      if (buf.queued) return -EINVAL;  // already queued
      buf.queued = true;
      buf.done = false;
      return 0;
    }
    case VIDIOC_STREAMON:
    case VIDIOC_STREAMOFF: {
      const auto* type = static_cast<const int*>(arg);
      if (*type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return -EINVAL;
      if (request == VIDIOC_STREAMON) {
        if (buffers_.empty()) return -EINVAL;
        if (!streaming_) {
          streaming_ = true;
          stream_start_ = clock_.now();
          next_frame_ = 0;
        }
      } else {
        streaming_ = false;
        for (auto& b : buffers_) b.queued = b.done = false;
        done_order_.clear();
      }
      return 0;
    }
    default: return -ENOTTY;
  }
}

void* FakeV4l2Device::mmap(std::size_t length, int fd, off_t offset, int* err) {
  std::scoped_lock lock(mutex_);
  if (!fds_.contains(fd)) {
    *err = EBADF;
    return nullptr;
  }
  if (!plugged_) {
    *err = ENODEV;
    return nullptr;
  }
  const auto i = static_cast<std::size_t>(offset / kOffsetStride);
  if (offset % kOffsetStride != 0 || i >= buffers_.size() || length > buffers_[i].data.size()) {
    *err = EINVAL;
    return nullptr;
  }
  return buffers_[i].data.data();
}

int FakeV4l2Device::munmap(void* addr, std::size_t length) {
  (void)addr;
  (void)length;
  return 0;
}

int FakeV4l2Device::poll(int fd, short events, short* revents, int timeout_ms) {
  (void)events;
  std::unique_lock lock(mutex_);
  if (!fds_.contains(fd)) {
    *revents = POLLNVAL;
    return 1;
  }
  auto ready = [&]() -> int {
    if (!plugged_) {
      *revents = POLLERR | POLLHUP;
      return 1;
    }
    pumpLocked();
    if (!done_order_.empty()) {
      *revents = POLLIN | POLLRDNORM;
      return 1;
    }
    *revents = 0;
    return 0;
  };
  if (ready() != 0 || timeout_ms == 0) return *revents != 0 ? 1 : 0;
  const auto deadline = clock_.now() + std::chrono::milliseconds(timeout_ms);
  const bool frame_coming = streaming_ && !stalled_ && nextFrameEndLocked() <= deadline;
  const auto wake = frame_coming ? nextFrameEndLocked() : deadline;
  lock.unlock();
  if (wake > clock_.now()) clock_.sleepFor(wake - clock_.now());
  lock.lock();
  return ready();
}

void FakeV4l2Device::unplug() {
  std::scoped_lock lock(mutex_);
  plugged_ = false;
}

void FakeV4l2Device::replug() {
  std::scoped_lock lock(mutex_);
  plugged_ = true;
  // A re-enumerated device: the old descriptors stay dead (ENODEV) until closed.
}

void FakeV4l2Device::stall(bool stalled) {
  std::scoped_lock lock(mutex_);
  if (stalled_ && !stalled) {  // resume at the current time, not with a burst of old frames
    const auto since = clock_.now() - stream_start_;
    next_frame_ = static_cast<std::uint64_t>(since / interval_);
  }
  stalled_ = stalled;
}

void FakeV4l2Device::corruptNext(int n, Corruption kind) {
  std::scoped_lock lock(mutex_);
  corrupt_left_ = n;
  corruption_ = kind;
}

void FakeV4l2Device::setGenerator(Generator g) {
  std::scoped_lock lock(mutex_);
  generator_ = std::move(g);
}

std::vector<std::uint32_t> FakeV4l2Device::controlLog() const {
  std::scoped_lock lock(mutex_);
  return control_log_;
}

int FakeV4l2Device::opens() const {
  std::scoped_lock lock(mutex_);
  return opens_;
}

int FakeV4l2Device::controlValue(std::uint32_t id) const {
  std::scoped_lock lock(mutex_);
  auto it = controls_.find(id);
  return it == controls_.end() ? -1 : it->second.value;
}

bool FakeV4l2Device::streaming() const {
  std::scoped_lock lock(mutex_);
  return streaming_;
}

int FakeV4l2Device::openFds() const {
  std::scoped_lock lock(mutex_);
  return static_cast<int>(fds_.size());
}

}  // namespace relcam::rig
