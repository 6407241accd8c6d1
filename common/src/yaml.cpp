#include "relcam/common/yaml.h"

#include <fmt/format.h>
#include <yaml.h>

#include <charconv>
#include <cmath>

#include "relcam/common/atomic_file.h"

namespace relcam::yaml {

const std::string& Node::file() const {
  static const std::string kUnknown = "<yaml>";
  return file_ ? *file_ : kUnknown;
}

std::string Node::where() const {
  return fmt::format("{}:{}:{}", file(), mark_.line, mark_.column);
}

Error Node::error(std::string_view message) const {
  return Error{ErrorCode::kParse, fmt::format("{}: {}", where(), message), 0};
}

bool Node::isNull() const {
  return kind_ == Kind::kScalar && plain_ &&
         (scalar_.empty() || scalar_ == "~" || scalar_ == "null" || scalar_ == "Null" ||
          scalar_ == "NULL");
}

const Node* Node::find(std::string_view key) const {
  if (kind_ != Kind::kMapping) return nullptr;
  for (std::size_t i = 0; i < keys_.size(); ++i) {
    if (keys_[i] == key) return &children_[i];
  }
  return nullptr;
}

/// Assembles nodes from libyaml events.
class Builder {
 public:
  Builder(std::shared_ptr<const std::string> file, const Limits& limits)
      : file_(std::move(file)), limits_(limits) {}

  Expected<Node> run(std::string_view text) {
    yaml_parser_t parser;
    if (yaml_parser_initialize(&parser) == 0) {
      return fail(ErrorCode::kIo, "libyaml: cannot initialise the parser");
    }
    struct Guard {
      yaml_parser_t* p;
      ~Guard() { yaml_parser_delete(p); }
    } guard{&parser};
    yaml_parser_set_input_string(&parser, reinterpret_cast<const unsigned char*>(text.data()),
                                 text.size());
    int documents = 0;
    for (;;) {
      yaml_event_t ev;
      if (yaml_parser_parse(&parser, &ev) == 0) {
        const Mark m{static_cast<int>(parser.problem_mark.line) + 1,
                     static_cast<int>(parser.problem_mark.column) + 1};
        std::string msg = parser.problem != nullptr ? parser.problem : "syntax error";
        if (parser.context != nullptr) msg += fmt::format(" ({})", parser.context);
        return errAt(m, msg);
      }
      struct EventGuard {
        yaml_event_t* e;
        ~EventGuard() { yaml_event_delete(e); }
      } eg{&ev};
      const Mark m{static_cast<int>(ev.start_mark.line) + 1,
                   static_cast<int>(ev.start_mark.column) + 1};
      switch (ev.type) {
        case YAML_STREAM_START_EVENT:
        case YAML_NO_EVENT: break;
        case YAML_STREAM_END_EVENT:
          if (!root_) return errAt(m, "the document is empty");
          return std::move(*root_);
        case YAML_DOCUMENT_START_EVENT:
          if (++documents > 1) return errAt(m, "only one YAML document is allowed per file");
          break;
        case YAML_DOCUMENT_END_EVENT: break;
        case YAML_ALIAS_EVENT: return errAt(m, "aliases (*name) are not allowed");
        case YAML_SCALAR_EVENT: {
          if (ev.data.scalar.anchor != nullptr) {
            return errAt(m, "anchors (&name) are not allowed");
          }
          if (ev.data.scalar.tag != nullptr && ev.data.scalar.plain_implicit == 0 &&
              ev.data.scalar.quoted_implicit == 0) {
            return errAt(m, "explicit tags are not allowed");
          }
          if (ev.data.scalar.length > limits_.max_scalar_bytes) {
            return errAt(m, fmt::format("a scalar of {} bytes exceeds the limit of {}",
                                        ev.data.scalar.length, limits_.max_scalar_bytes));
          }
          std::string value(reinterpret_cast<const char*>(ev.data.scalar.value),
                            ev.data.scalar.length);
          for (unsigned char c : value) {
            if ((c < 0x20 && c != '\t' && c != '\n') || c == 0x7f) {
              return errAt(m, fmt::format("control character 0x{:02x} in a scalar", c));
            }
          }
          Node n = make(Node::Kind::kScalar, m);
          n.scalar_ = std::move(value);
          n.plain_ = ev.data.scalar.style == YAML_PLAIN_SCALAR_STYLE;
          if (auto r = add(std::move(n)); !r) return std::unexpected(r.error());
          break;
        }
        case YAML_SEQUENCE_START_EVENT:
        case YAML_MAPPING_START_EVENT: {
          const bool seq = ev.type == YAML_SEQUENCE_START_EVENT;
          const auto* anchor = seq ? ev.data.sequence_start.anchor : ev.data.mapping_start.anchor;
          const auto* tag = seq ? ev.data.sequence_start.tag : ev.data.mapping_start.tag;
          const int implicit =
              seq ? ev.data.sequence_start.implicit : ev.data.mapping_start.implicit;
          if (anchor != nullptr) return errAt(m, "anchors (&name) are not allowed");
          if (tag != nullptr && implicit == 0) return errAt(m, "explicit tags are not allowed");
          if (!stack_.empty() && stack_.back().node.isMapping() && !stack_.back().key) {
            return errAt(m, "mapping keys must be scalars");
          }
          if (static_cast<int>(stack_.size()) >= limits_.max_depth) {
            return errAt(m, fmt::format("nesting deeper than {} levels", limits_.max_depth));
          }
          auto counted = count(m);
          if (!counted) return std::unexpected(counted.error());
          stack_.push_back(
              Frame{make(seq ? Node::Kind::kSequence : Node::Kind::kMapping, m), {}, {}, {}});
          break;
        }
        case YAML_SEQUENCE_END_EVENT:
        case YAML_MAPPING_END_EVENT: {
          Node done = std::move(stack_.back().node);
          stack_.pop_back();
          if (auto r = attach(std::move(done)); !r) return std::unexpected(r.error());
          break;
        }
      }
    }
  }

 private:
  struct Frame {
    Node node;
    std::optional<std::string> key;  ///< a mapping's pending key
    Mark key_mark;
    std::set<std::string, std::less<>> seen;
  };

  std::unexpected<Error> errAt(Mark m, std::string_view msg) const {
    return std::unexpected(
        Error{ErrorCode::kParse, fmt::format("{}:{}:{}: {}", *file_, m.line, m.column, msg), 0});
  }

  Node make(Node::Kind k, Mark m) const {
    Node n;
    n.kind_ = k;
    n.mark_ = m;
    n.file_ = file_;
    return n;
  }

  Expected<void> count(Mark m) {
    if (++nodes_ > limits_.max_nodes) {
      return errAt(m, fmt::format("more than {} nodes", limits_.max_nodes));
    }
    return {};
  }

  /// A scalar: a mapping key, or a value.
  Expected<void> add(Node n) {
    if (auto c = count(n.mark_); !c) return c;
    if (!stack_.empty() && stack_.back().node.isMapping() && !stack_.back().key) {
      Frame& f = stack_.back();
      if (!f.seen.insert(n.scalar_).second) {
        return errAt(n.mark_, fmt::format("duplicate key '{}'", n.scalar_));
      }
      f.key = std::move(n.scalar_);
      f.key_mark = n.mark_;
      return {};
    }
    return attach(std::move(n));
  }

  Expected<void> attach(Node n) {
    if (stack_.empty()) {
      root_ = std::move(n);
      return {};
    }
    Frame& f = stack_.back();
    if (f.node.isMapping()) {
      f.node.keys_.push_back(std::move(*f.key));
      f.node.key_marks_.push_back(f.key_mark);
      f.key.reset();
    }
    f.node.children_.push_back(std::move(n));
    return {};
  }

  std::shared_ptr<const std::string> file_;
  Limits limits_;
  std::vector<Frame> stack_;
  std::optional<Node> root_;
  std::size_t nodes_ = 0;
};

Expected<Node> parseString(std::string_view text, std::string file_name, const Limits& limits) {
  if (text.size() > limits.max_bytes) {
    return fail(ErrorCode::kInvalidArgument, fmt::format("{}: {} bytes, more than the limit of {}",
                                                         file_name, text.size(), limits.max_bytes));
  }
  Builder b(std::make_shared<const std::string>(std::move(file_name)), limits);
  return b.run(text);
}

Expected<Node> parseFile(const std::filesystem::path& path, const Limits& limits) {
  auto text = readFile(path, limits.max_bytes);
  if (!text) return std::unexpected(text.error());
  return parseString(*text, path.string(), limits);
}

Expected<std::string> asString(const Node& n) {
  if (!n.isScalar()) return std::unexpected(n.error("expected a string"));
  return n.scalar();
}

Expected<double> asDouble(const Node& n) {
  if (!n.isScalar() || n.scalar().empty()) return std::unexpected(n.error("expected a number"));
  const std::string& s = n.scalar();
  double v = 0;
  const char* begin = s.data();
  if (*begin == '+') ++begin;  // YAML allows a leading plus; from_chars does not
  const auto [p, ec] = std::from_chars(begin, s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size() || !std::isfinite(v)) {
    return std::unexpected(n.error(fmt::format("'{}' is not a finite number", s)));
  }
  return v;
}

Expected<long long> asInteger(const Node& n, long long min, long long max) {
  if (!n.isScalar() || n.scalar().empty()) return std::unexpected(n.error("expected an integer"));
  const std::string& s = n.scalar();
  long long v = 0;
  const char* begin = s.data();
  if (*begin == '+') ++begin;
  const auto [p, ec] = std::from_chars(begin, s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size()) {
    return std::unexpected(n.error(fmt::format("'{}' is not an integer", s)));
  }
  if (v < min || v > max) {
    return std::unexpected(n.error(fmt::format("{} is outside [{}, {}]", v, min, max)));
  }
  return v;
}

Expected<bool> asBool(const Node& n) {
  if (n.isScalar() && n.plain()) {
    if (n.scalar() == "true") return true;
    if (n.scalar() == "false") return false;
  }
  return std::unexpected(n.error(fmt::format("expected true or false, not '{}'", n.scalar())));
}

Expected<MapReader> MapReader::of(const Node& node, std::string_view what) {
  if (!node.isMapping()) {
    return std::unexpected(node.error(fmt::format("{} must be a mapping", what)));
  }
  return MapReader(node, std::string(what));
}

Expected<const Node*> MapReader::required(std::string_view key) {
  asked_.emplace(key);
  const Node* n = node_->find(key);
  if (n == nullptr || n->isNull()) {
    return std::unexpected(node_->error(fmt::format("{}: missing key '{}'", what_, key)));
  }
  return n;
}

const Node* MapReader::optional(std::string_view key) {
  asked_.emplace(key);
  const Node* n = node_->find(key);
  return (n == nullptr || n->isNull()) ? nullptr : n;
}

Expected<long long> MapReader::requiredInteger(std::string_view key, long long min, long long max) {
  auto n = required(key);
  if (!n) return std::unexpected(n.error());
  return asInteger(**n, min, max);
}

Expected<long long> MapReader::optionalInteger(std::string_view key, long long fallback,
                                               long long min, long long max) {
  const Node* n = optional(key);
  if (n == nullptr) return fallback;
  auto v = asInteger(*n, min, max);
  if (!v) {
    Error e = v.error();  // file:line:column, then the field it is about
    e.message = fmt::format("{}: {}", key, e.message);
    return std::unexpected(std::move(e));
  }
  return v;
}

Expected<void> MapReader::finish() const {
  const auto& keys = node_->keys();
  for (std::size_t i = 0; i < keys.size(); ++i) {
    if (asked_.contains(keys[i])) continue;
    std::string known;
    for (const auto& k : asked_) known += (known.empty() ? "" : ", ") + k;
    const Mark m = node_->keyMarks()[i];
    return fail(ErrorCode::kParse,
                fmt::format("{}:{}:{}: unknown key '{}'{} (known: {})", node_->file(), m.line,
                            m.column, keys[i], what_.empty() ? "" : " in " + what_, known));
  }
  return {};
}

}  // namespace relcam::yaml
