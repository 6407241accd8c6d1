#include "relcam/common/error.h"

#include <cstring>

namespace relcam {

const char* errorCodeName(ErrorCode code) {
  switch (code) {
    case ErrorCode::kInvalidArgument: return "invalid argument";
    case ErrorCode::kParse: return "parse error";
    case ErrorCode::kIo: return "I/O error";
    case ErrorCode::kCorrupt: return "corrupt file";
    case ErrorCode::kUnsupported: return "unsupported";
    case ErrorCode::kNumerical: return "numerical failure";
  }
  return "error";
}

std::string Error::describe() const {
  std::string s = message;
  if (sys_errno != 0) {
    s += " (";
    s += std::strerror(sys_errno);
    s += ")";
  }
  return s;
}

}  // namespace relcam
