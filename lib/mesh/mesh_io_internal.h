// mesh_io_internal.h: byte-level and text-level helpers shared by the mesh
// readers and writers in mesh_io.cc. Not part of the public API.
//
// Everything here is bounds-checked: a cursor never reads past the end of its
// buffer, numbers are parsed with std::from_chars (locale-independent, no
// allocation) and every failure is reported to the caller as `false`.
#ifndef BLENDSEG_MESH_MESH_IO_INTERNAL_H_
#define BLENDSEG_MESH_MESH_IO_INTERNAL_H_

#include <charconv>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <system_error>

namespace blendseg::mesh_io_internal {

inline constexpr bool kHostIsLittleEndian = __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__;

// IsSpace is true for the ASCII blanks that separate tokens (space, tab, CR,
// LF, vertical tab, form feed).
inline bool IsSpace(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' || c == '\f';
}

// IsBlank is true for in-line blanks (space, tab, CR, vertical tab, form
// feed): everything IsSpace accepts except the line feed.
inline bool IsBlank(char c) { return c != '\n' && IsSpace(c); }

// EqualsIgnoreCase compares two ASCII strings case-insensitively.
inline bool EqualsIgnoreCase(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    char x = a[i], y = b[i];
    if (x >= 'A' && x <= 'Z') x = static_cast<char>(x - 'A' + 'a');
    if (y >= 'A' && y <= 'Z') y = static_cast<char>(y - 'A' + 'a');
    if (x != y) return false;
  }
  return true;
}

// ParseDouble parses the whole of `token` as a decimal floating-point number
// (an optional leading '+' is accepted; "inf" and "nan" are accepted too, the
// validation stage rejects them). False for an empty token, trailing garbage
// or a value out of double range.
inline bool ParseDouble(std::string_view token, double* out) {
  const char* begin = token.data();
  const char* end = begin + token.size();
  if (begin != end && *begin == '+') ++begin;
  if (begin == end) return false;
  const std::from_chars_result r = std::from_chars(begin, end, *out);
  return r.ec == std::errc() && r.ptr == end;
}

// ParseInt64 parses the whole of `token` as a decimal integer (optional
// leading '+' or '-'). False on empty input, garbage or overflow.
inline bool ParseInt64(std::string_view token, int64_t* out) {
  const char* begin = token.data();
  const char* end = begin + token.size();
  if (begin != end && *begin == '+') ++begin;
  if (begin == end) return false;
  const std::from_chars_result r = std::from_chars(begin, end, *out);
  return r.ec == std::errc() && r.ptr == end;
}

// ParseUint64 parses the whole of `token` as a non-negative decimal integer.
inline bool ParseUint64(std::string_view token, uint64_t* out) {
  const char* begin = token.data();
  const char* end = begin + token.size();
  if (begin != end && *begin == '+') ++begin;
  if (begin == end || *begin == '-') return false;
  const std::from_chars_result r = std::from_chars(begin, end, *out);
  return r.ec == std::errc() && r.ptr == end;
}

// NextToken removes the first blank-separated token from `*text` and stores
// it in `*token`; false when only blanks are left.
inline bool NextToken(std::string_view* text, std::string_view* token) {
  size_t i = 0;
  while (i < text->size() && IsSpace((*text)[i])) ++i;
  if (i == text->size()) {
    *text = std::string_view();
    return false;
  }
  size_t j = i;
  while (j < text->size() && !IsSpace((*text)[j])) ++j;
  *token = text->substr(i, j - i);
  *text = text->substr(j);
  return true;
}

// LineReader splits a buffer into lines. Lines end at '\n'; a '\r' before it
// (CRLF) is removed. Line numbers start at 1.
class LineReader {
 public:
  explicit LineReader(std::string_view text) : text_(text) {}

  // Next stores the next line (without its terminator) and returns true, or
  // returns false at the end of the buffer.
  bool Next(std::string_view* line) {
    if (pos_ >= text_.size()) return false;
    const size_t nl = text_.find('\n', pos_);
    const size_t end = nl == std::string_view::npos ? text_.size() : nl;
    size_t stop = end;
    if (stop > pos_ && text_[stop - 1] == '\r') --stop;
    *line = text_.substr(pos_, stop - pos_);
    pos_ = nl == std::string_view::npos ? text_.size() : nl + 1;
    ++line_number_;
    return true;
  }

  // line_number of the line Next returned last (0 before the first call).
  int64_t line_number() const { return line_number_; }
  // Offset of the first byte not yet returned.
  size_t position() const { return pos_; }
  // Bytes not yet returned.
  size_t remaining() const { return text_.size() - pos_; }

 private:
  std::string_view text_;
  size_t pos_ = 0;
  int64_t line_number_ = 0;
};

// Load reads a T stored at `p` (unaligned), reversing the bytes when
// `swap` is set (file byte order differs from the host's).
template <typename T>
inline T Load(const char* p, bool swap) {
  unsigned char bytes[sizeof(T)];
  std::memcpy(bytes, p, sizeof(T));
  if (swap) {
    for (size_t i = 0; i < sizeof(T) / 2; ++i) {
      const unsigned char t = bytes[i];
      bytes[i] = bytes[sizeof(T) - 1 - i];
      bytes[sizeof(T) - 1 - i] = t;
    }
  }
  T value;
  std::memcpy(&value, bytes, sizeof(T));
  return value;
}

// AppendLittleEndian appends the bytes of `value` to `out` in little-endian
// order.
template <typename T>
inline void AppendLittleEndian(T value, std::string* out) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  if (!kHostIsLittleEndian) {
    for (size_t i = 0; i < sizeof(T) / 2; ++i) {
      const char t = bytes[i];
      bytes[i] = bytes[sizeof(T) - 1 - i];
      bytes[sizeof(T) - 1 - i] = t;
    }
  }
  out->append(bytes, sizeof(T));
}

// AppendNumber appends the shortest decimal text that reads back as exactly
// `value` (std::to_chars round-trip guarantee).
inline void AppendNumber(double value, std::string* out) {
  char buffer[64];
  const std::to_chars_result r = std::to_chars(buffer, buffer + sizeof(buffer), value);
  out->append(buffer, static_cast<size_t>(r.ptr - buffer));
}

inline void AppendNumber(int64_t value, std::string* out) {
  char buffer[32];
  const std::to_chars_result r = std::to_chars(buffer, buffer + sizeof(buffer), value);
  out->append(buffer, static_cast<size_t>(r.ptr - buffer));
}

}  // namespace blendseg::mesh_io_internal

#endif  // BLENDSEG_MESH_MESH_IO_INTERNAL_H_
