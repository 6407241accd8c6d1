#pragma once
// Error values used across relcam modules. No exception crosses a module boundary:
// fallible APIs return relcam::Expected<T>.

#include <expected>
#include <string>
#include <system_error>

namespace relcam {

/// Broad classes of failure; the message says what exactly went wrong and where.
enum class ErrorCode {
  kInvalidArgument,  ///< a caller passed a value outside its documented domain
  kParse,            ///< a file or input line could not be parsed (message names file:line)
  kIo,               ///< the operating system refused a read, write or rename (errno kept)
  kCorrupt,          ///< a file has the right name but the wrong content (hash, size, magic)
  kUnsupported,      ///< a valid request that this build cannot serve
  kNumerical,        ///< a computation failed its own accuracy or sanity check
};

/// An error: a code, a human-readable message and, for I/O, the raw errno.
struct Error {
  ErrorCode code = ErrorCode::kInvalidArgument;
  std::string message;
  int sys_errno = 0;  ///< 0 unless the failure came from a system call

  [[nodiscard]] std::string describe() const;
};

template <class T>
using Expected = std::expected<T, Error>;

/// Shorthand for returning an error: `return fail(ErrorCode::kParse, "...")`.
inline std::unexpected<Error> fail(ErrorCode code, std::string message, int sys_errno = 0) {
  return std::unexpected<Error>(Error{code, std::move(message), sys_errno});
}

[[nodiscard]] const char* errorCodeName(ErrorCode code);

}  // namespace relcam
