// json_writer.h: a small streaming JSON writer for the client's output files
// (result.json, bench JSON). It writes straight to a std::ostream, so a
// 5M-entry face_patch array never becomes one big string in memory.
#ifndef BLENDSEG_CLIENT_JSON_WRITER_H_
#define BLENDSEG_CLIENT_JSON_WRITER_H_

#include <cstdint>
#include <ostream>
#include <string>
#include <string_view>
#include <vector>

namespace blendseg::client {

// JsonWriter emits one JSON value, built by nested Begin/End calls.
//
// Numbers: doubles are written in the shortest form that parses back to the
// same double (std::to_chars), so every value round-trips exactly; NaN and
// +-Inf have no JSON spelling and are written as null. Integers are written
// exactly.
//
// Layout: containers opened with `multiline = true` put each element on its
// own line, indented by two spaces per level; others are written compactly
// (so a long int array stays on one line). Commas and colons are inserted by
// the writer.
//
// Misuse (a value where a key is expected, End without Begin, a key outside
// an object) is a programming error; the writer records it and ok() turns
// false, and it never throws. The stream's own failure (disk full) also
// makes ok() false; check ok() after Finish().
class JsonWriter {
 public:
  // `out` must outlive the writer.
  explicit JsonWriter(std::ostream& out) : out_(out) {}

  // BeginObject / BeginArray open a container as the next value.
  void BeginObject(bool multiline = false);
  void EndObject();
  void BeginArray(bool multiline = false);
  void EndArray();

  // Key writes an object key; the next call must write its value.
  void Key(std::string_view key);

  // Scalar values.
  void Null();
  void Bool(bool value);
  void Int(int64_t value);
  void Uint(uint64_t value);
  void Double(double value);  // NaN / Inf -> null
  void String(std::string_view value);

  // Vec3 writes [x, y, z] compactly.
  void Vec3(double x, double y, double z);

  // Finish ends the document with a newline and flushes. It returns ok().
  bool Finish();

  // ok is false after misuse or a stream failure.
  bool ok() const { return !misused_ && static_cast<bool>(out_); }

  // Whether the last problem was misuse (for the error message).
  bool misused() const { return misused_; }

 private:
  struct Frame {
    bool is_object;
    bool multiline;
    bool empty = true;
    bool expect_value = false;  // objects: a key was written
  };
  // BeforeValue writes the separator a value needs at the current position.
  void BeforeValue();
  void NewlineIndent(size_t depth);
  void WriteEscaped(std::string_view s);

  std::ostream& out_;
  std::vector<Frame> stack_;
  bool misused_ = false;
  bool root_written_ = false;
};

// FormatJsonDouble is the text JsonWriter::Double writes ("null" for NaN and
// Inf); exposed for tests and for messages.
std::string FormatJsonDouble(double value);

}  // namespace blendseg::client

#endif  // BLENDSEG_CLIENT_JSON_WRITER_H_
