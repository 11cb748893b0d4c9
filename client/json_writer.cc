#include "json_writer.h"

#include <charconv>
#include <cmath>
#include <cstdio>

namespace blendseg::client {

std::string FormatJsonDouble(double value) {
  if (!std::isfinite(value)) return "null";
  char buf[64];
  // Shortest representation that round-trips (C++17 to_chars, no format).
  const auto [end, ec] = std::to_chars(buf, buf + sizeof(buf), value);
  if (ec != std::errc()) {
    // Cannot happen for a 64-byte buffer; fall back to 17 significant digits.
    std::snprintf(buf, sizeof(buf), "%.17g", value);
    return buf;
  }
  return std::string(buf, end);
}

void JsonWriter::NewlineIndent(size_t depth) {
  out_.put('\n');
  for (size_t i = 0; i < depth; ++i) out_.write("  ", 2);
}

void JsonWriter::BeforeValue() {
  if (stack_.empty()) {
    if (root_written_) misused_ = true;
    root_written_ = true;
    return;
  }
  Frame& top = stack_.back();
  if (top.is_object) {
    // The key already wrote the separator.
    if (!top.expect_value) misused_ = true;
    top.expect_value = false;
    return;
  }
  if (!top.empty) out_.put(',');
  if (top.multiline) {
    NewlineIndent(stack_.size());
  } else if (!top.empty) {
    out_.put(' ');
  }
  top.empty = false;
}

void JsonWriter::BeginObject(bool multiline) {
  BeforeValue();
  out_.put('{');
  stack_.push_back(Frame{true, multiline});
}

void JsonWriter::EndObject() {
  if (stack_.empty() || !stack_.back().is_object || stack_.back().expect_value) {
    misused_ = true;
    return;
  }
  const Frame top = stack_.back();
  stack_.pop_back();
  if (top.multiline && !top.empty) NewlineIndent(stack_.size());
  out_.put('}');
}

void JsonWriter::BeginArray(bool multiline) {
  BeforeValue();
  out_.put('[');
  stack_.push_back(Frame{false, multiline});
}

void JsonWriter::EndArray() {
  if (stack_.empty() || stack_.back().is_object) {
    misused_ = true;
    return;
  }
  const Frame top = stack_.back();
  stack_.pop_back();
  if (top.multiline && !top.empty) NewlineIndent(stack_.size());
  out_.put(']');
}

void JsonWriter::Key(std::string_view key) {
  if (stack_.empty() || !stack_.back().is_object || stack_.back().expect_value) {
    misused_ = true;
    return;
  }
  Frame& top = stack_.back();
  if (!top.empty) out_.put(',');
  if (top.multiline) {
    NewlineIndent(stack_.size());
  } else if (!top.empty) {
    out_.put(' ');
  }
  top.empty = false;
  WriteEscaped(key);
  out_.write(": ", 2);
  top.expect_value = true;
}

void JsonWriter::Null() {
  BeforeValue();
  out_.write("null", 4);
}

void JsonWriter::Bool(bool value) {
  BeforeValue();
  if (value) {
    out_.write("true", 4);
  } else {
    out_.write("false", 5);
  }
}

void JsonWriter::Int(int64_t value) {
  BeforeValue();
  char buf[24];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof(buf), value);
  out_.write(buf, end - buf);
}

void JsonWriter::Uint(uint64_t value) {
  BeforeValue();
  char buf[24];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof(buf), value);
  out_.write(buf, end - buf);
}

void JsonWriter::Double(double value) {
  BeforeValue();
  if (!std::isfinite(value)) {
    out_.write("null", 4);
    return;
  }
  char buf[64];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof(buf), value);
  if (ec == std::errc()) {
    out_.write(buf, end - buf);
  } else {
    const std::string text = FormatJsonDouble(value);
    out_.write(text.data(), static_cast<std::streamsize>(text.size()));
  }
}

void JsonWriter::String(std::string_view value) {
  BeforeValue();
  WriteEscaped(value);
}

void JsonWriter::Vec3(double x, double y, double z) {
  BeginArray(false);
  Double(x);
  Double(y);
  Double(z);
  EndArray();
}

void JsonWriter::WriteEscaped(std::string_view s) {
  out_.put('"');
  for (const char c : s) {
    const auto u = static_cast<unsigned char>(c);
    switch (c) {
      case '"':
        out_.write("\\\"", 2);
        break;
      case '\\':
        out_.write("\\\\", 2);
        break;
      case '\n':
        out_.write("\\n", 2);
        break;
      case '\r':
        out_.write("\\r", 2);
        break;
      case '\t':
        out_.write("\\t", 2);
        break;
      default:
        if (u < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof(buf), "\\u%04x", u);
          out_.write(buf, 6);
        } else {
          // Bytes >= 0x80 pass through: the input is UTF-8 (file paths,
          // server messages).
          out_.put(c);
        }
    }
  }
  out_.put('"');
}

bool JsonWriter::Finish() {
  if (!stack_.empty() || !root_written_) misused_ = true;
  out_.put('\n');
  out_.flush();
  return ok();
}

}  // namespace blendseg::client
