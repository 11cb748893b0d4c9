// mesh_io.cc: PLY, OBJ, OFF, STL and Draco readers and writers.
//
// Hostile input: every reader checks each read against the end of the buffer
// and bounds every count a header declares by the bytes that actually follow
// it before allocating anything, so a 1 kB file claiming 2^31 faces fails in
// O(1) with INVALID_ARGUMENT. Binary data is decoded with memcpy (no aligned
// or type-punned loads); text is parsed with std::from_chars on the buffer.
#include "mesh/mesh_io.h"

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <limits>
#include <new>
#include <optional>
#include <system_error>

#include "absl/container/flat_hash_set.h"
#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "common/status_macros.h"
#include "mesh/draco_codec.h"
#include "mesh/mesh_io_internal.h"

namespace blendseg {
namespace {

using mesh_io_internal::AppendLittleEndian;
using mesh_io_internal::AppendNumber;
using mesh_io_internal::EqualsIgnoreCase;
using mesh_io_internal::IsSpace;
using mesh_io_internal::kHostIsLittleEndian;
using mesh_io_internal::LineReader;
using mesh_io_internal::Load;
using mesh_io_internal::NextToken;
using mesh_io_internal::ParseDouble;
using mesh_io_internal::ParseInt64;
using mesh_io_internal::ParseUint64;

constexpr int64_t kMaxIndex = std::numeric_limits<int32_t>::max();

// Sv converts a std::string_view for absl::StrCat (Debian's Abseil has its own
// absl::string_view).
absl::string_view Sv(std::string_view s) { return absl::string_view(s.data(), s.size()); }

// Quote shows at most 40 characters of a token in an error message.
std::string Quote(std::string_view token) {
  std::string out = "'";
  for (char c : token.substr(0, 40)) {
    out += (c >= 0x20 && c < 0x7f) ? c : '?';
  }
  if (token.size() > 40) out += "...";
  out += "'";
  return out;
}

absl::Status CornerCountError(absl::string_view format, int64_t face, int64_t corners) {
  return absl::InvalidArgumentError(absl::StrCat(format, ": face ", face, " has ", corners,
                                                 " corners; only triangles are supported"));
}

// CheckFaceIndices verifies that every corner refers to an existing vertex.
absl::Status CheckFaceIndices(const Mesh& mesh, absl::string_view what) {
  const int64_t num_vertices = static_cast<int64_t>(mesh.positions.size());
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int64_t v = mesh.faces[f][k];
      if (v < 0 || v >= num_vertices) {
        return absl::InvalidArgumentError(
            absl::StrCat(what, ": face ", f, " corner ", k, " refers to vertex ", v, " but the ",
                         what == "mesh" ? "mesh" : "file", " has ", num_vertices, " vertices"));
      }
    }
  }
  return absl::OkStatus();
}

// StripComment removes everything from the first '#' on.
std::string_view StripComment(std::string_view line) {
  const size_t hash = line.find('#');
  return hash == std::string_view::npos ? line : line.substr(0, hash);
}

bool IsBlankLine(std::string_view line) {
  for (char c : line) {
    if (!IsSpace(c)) return false;
  }
  return true;
}

// ---------------------------------------------------------------- PLY read

enum class PlyType : uint8_t { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

std::optional<PlyType> ParsePlyType(std::string_view name) {
  struct Entry {
    const char* name;
    PlyType type;
  };
  static constexpr Entry kTypes[] = {
      {"char", PlyType::kInt8},     {"int8", PlyType::kInt8},      {"uchar", PlyType::kUint8},
      {"uint8", PlyType::kUint8},   {"short", PlyType::kInt16},    {"int16", PlyType::kInt16},
      {"ushort", PlyType::kUint16}, {"uint16", PlyType::kUint16},  {"int", PlyType::kInt32},
      {"int32", PlyType::kInt32},   {"uint", PlyType::kUint32},    {"uint32", PlyType::kUint32},
      {"float", PlyType::kFloat32}, {"float32", PlyType::kFloat32}, {"double", PlyType::kFloat64},
      {"float64", PlyType::kFloat64},
  };
  for (const Entry& e : kTypes) {
    if (name == e.name) return e.type;
  }
  return std::nullopt;
}

size_t PlyTypeSize(PlyType type) {
  switch (type) {
    case PlyType::kInt8:
    case PlyType::kUint8:
      return 1;
    case PlyType::kInt16:
    case PlyType::kUint16:
      return 2;
    case PlyType::kInt32:
    case PlyType::kUint32:
    case PlyType::kFloat32:
      return 4;
    case PlyType::kFloat64:
      return 8;
  }
  return 1;
}

bool IsIntegerType(PlyType type) { return type != PlyType::kFloat32 && type != PlyType::kFloat64; }

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kFloat32;  // the value type; the item type of a list
  bool is_list = false;
  PlyType count_type = PlyType::kUint8;  // lists only
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> properties;
};

enum class PlyEncoding { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

struct PlyHeader {
  PlyEncoding encoding = PlyEncoding::kAscii;
  std::vector<PlyElement> elements;
  size_t data_offset = 0;
};

absl::StatusOr<PlyHeader> ParsePlyHeader(std::string_view bytes) {
  LineReader lines(bytes);
  std::string_view line;
  std::string_view token;
  if (!lines.Next(&line) || !NextToken(&line, &token) || token != "ply" ||
      NextToken(&line, &token)) {
    return absl::InvalidArgumentError("PLY: not a PLY file (the first line is not 'ply')");
  }
  PlyHeader header;
  bool have_format = false;
  while (lines.Next(&line)) {
    const int64_t n = lines.line_number();
    std::string_view rest = line;
    if (!NextToken(&rest, &token)) continue;  // blank line
    if (token == "comment" || token == "obj_info") continue;
    if (token == "end_header") {
      if (!have_format) return absl::InvalidArgumentError("PLY: header has no 'format' line");
      header.data_offset = lines.position();
      return header;
    }
    if (token == "format") {
      std::string_view encoding, version;
      if (!NextToken(&rest, &encoding) || !NextToken(&rest, &version)) {
        return absl::InvalidArgumentError(
            absl::StrCat("PLY: header line ", n, ": expected 'format <encoding> 1.0'"));
      }
      if (encoding == "ascii") {
        header.encoding = PlyEncoding::kAscii;
      } else if (encoding == "binary_little_endian") {
        header.encoding = PlyEncoding::kBinaryLittleEndian;
      } else if (encoding == "binary_big_endian") {
        header.encoding = PlyEncoding::kBinaryBigEndian;
      } else {
        return absl::InvalidArgumentError(
            absl::StrCat("PLY: header line ", n, ": unknown format ", Quote(encoding)));
      }
      have_format = true;
      continue;
    }
    if (token == "element") {
      std::string_view name, count;
      PlyElement element;
      if (!NextToken(&rest, &name) || !NextToken(&rest, &count) ||
          !ParseUint64(count, &element.count)) {
        return absl::InvalidArgumentError(
            absl::StrCat("PLY: header line ", n, ": expected 'element <name> <count>'"));
      }
      element.name = std::string(name);
      for (const PlyElement& e : header.elements) {
        if (e.name == element.name) {
          return absl::InvalidArgumentError(absl::StrCat("PLY: header line ", n, ": element ",
                                                         Quote(name), " is declared twice"));
        }
      }
      header.elements.push_back(std::move(element));
      continue;
    }
    if (token == "property") {
      if (header.elements.empty()) {
        return absl::InvalidArgumentError(
            absl::StrCat("PLY: header line ", n, ": property before any element"));
      }
      PlyProperty property;
      std::string_view type, name;
      if (!NextToken(&rest, &type)) {
        return absl::InvalidArgumentError(
            absl::StrCat("PLY: header line ", n, ": property without a type"));
      }
      if (type == "list") {
        std::string_view count_type, item_type;
        if (!NextToken(&rest, &count_type) || !NextToken(&rest, &item_type) ||
            !NextToken(&rest, &name)) {
          return absl::InvalidArgumentError(absl::StrCat(
              "PLY: header line ", n, ": expected 'property list <count type> <type> <name>'"));
        }
        const std::optional<PlyType> ct = ParsePlyType(count_type);
        const std::optional<PlyType> it = ParsePlyType(item_type);
        if (!ct || !it) {
          return absl::InvalidArgumentError(absl::StrCat("PLY: header line ", n,
                                                         ": unknown type ",
                                                         Quote(!ct ? count_type : item_type)));
        }
        if (!IsIntegerType(*ct)) {
          return absl::InvalidArgumentError(absl::StrCat(
              "PLY: header line ", n, ": list count type ", Quote(count_type), " is not an integer"));
        }
        property.is_list = true;
        property.count_type = *ct;
        property.type = *it;
      } else {
        const std::optional<PlyType> t = ParsePlyType(type);
        if (!t || !NextToken(&rest, &name)) {
          return absl::InvalidArgumentError(
              absl::StrCat("PLY: header line ", n, ": expected 'property <type> <name>', got type ",
                           Quote(type)));
        }
        property.type = *t;
      }
      property.name = std::string(name);
      header.elements.back().properties.push_back(std::move(property));
      continue;
    }
    return absl::InvalidArgumentError(
        absl::StrCat("PLY: header line ", n, ": unknown keyword ", Quote(token)));
  }
  return absl::InvalidArgumentError("PLY: the header has no 'end_header' line");
}

// PlyDataReader reads the values after the header, in either encoding.
class PlyDataReader {
 public:
  PlyDataReader(std::string_view data, PlyEncoding encoding)
      : data_(data),
        ascii_(encoding == PlyEncoding::kAscii),
        swap_((encoding == PlyEncoding::kBinaryLittleEndian) != kHostIsLittleEndian) {}

  bool ascii() const { return ascii_; }
  size_t remaining() const { return data_.size() - pos_; }

  // ReadDouble reads one value of `type` as a double.
  bool ReadDouble(PlyType type, double* out) {
    if (ascii_) {
      std::string_view token;
      if (!Token(&token)) return false;
      if (!ParseDouble(token, out)) return Malformed(token);
      return true;
    }
    const size_t size = PlyTypeSize(type);
    if (remaining() < size) return false;
    const char* p = data_.data() + pos_;
    pos_ += size;
    switch (type) {
      case PlyType::kInt8: *out = Load<int8_t>(p, swap_); break;
      case PlyType::kUint8: *out = Load<uint8_t>(p, swap_); break;
      case PlyType::kInt16: *out = Load<int16_t>(p, swap_); break;
      case PlyType::kUint16: *out = Load<uint16_t>(p, swap_); break;
      case PlyType::kInt32: *out = Load<int32_t>(p, swap_); break;
      case PlyType::kUint32: *out = Load<uint32_t>(p, swap_); break;
      case PlyType::kFloat32: *out = Load<float>(p, swap_); break;
      case PlyType::kFloat64: *out = Load<double>(p, swap_); break;
    }
    return true;
  }

  // ReadInt reads one value of integer `type`.
  bool ReadInt(PlyType type, int64_t* out) {
    if (ascii_) {
      std::string_view token;
      if (!Token(&token)) return false;
      if (!ParseInt64(token, out)) return Malformed(token);
      return true;
    }
    const size_t size = PlyTypeSize(type);
    if (remaining() < size) return false;
    const char* p = data_.data() + pos_;
    pos_ += size;
    switch (type) {
      case PlyType::kInt8: *out = Load<int8_t>(p, swap_); break;
      case PlyType::kUint8: *out = Load<uint8_t>(p, swap_); break;
      case PlyType::kInt16: *out = Load<int16_t>(p, swap_); break;
      case PlyType::kUint16: *out = Load<uint16_t>(p, swap_); break;
      case PlyType::kInt32: *out = Load<int32_t>(p, swap_); break;
      case PlyType::kUint32: *out = Load<uint32_t>(p, swap_); break;
      case PlyType::kFloat32:
      case PlyType::kFloat64:
        return false;  // the header parser only lets integer types get here
    }
    return true;
  }

  // Skip skips `n` values of `type`.
  bool Skip(PlyType type, uint64_t n) {
    if (ascii_) {
      if (n > remaining()) return false;  // every value takes at least a byte
      std::string_view token;
      for (uint64_t i = 0; i < n; ++i) {
        if (!Token(&token)) return false;
      }
      return true;
    }
    const size_t size = PlyTypeSize(type);
    if (n > remaining() / size) return false;
    pos_ += static_cast<size_t>(n) * size;
    return true;
  }

  // SkipProperty skips one value of `property` (a scalar or a whole list).
  bool SkipProperty(const PlyProperty& property) {
    if (!property.is_list) return Skip(property.type, 1);
    int64_t count = 0;
    if (!ReadInt(property.count_type, &count)) return false;
    if (count < 0) {
      malformed_ = "negative list length " + std::to_string(count);
      return false;
    }
    return Skip(property.type, static_cast<uint64_t>(count));
  }

  // SkipBytes skips `n` bytes of binary data.
  bool SkipBytes(uint64_t n) {
    if (n > remaining()) return false;
    pos_ += static_cast<size_t>(n);
    return true;
  }

  // Problem describes why the last read failed.
  std::string Problem() const {
    if (!malformed_.empty()) return malformed_;
    return "the data ends early";
  }

 private:
  bool Token(std::string_view* token) {
    std::string_view rest = data_.substr(pos_);
    if (!NextToken(&rest, token)) {
      pos_ = data_.size();
      return false;
    }
    pos_ = data_.size() - rest.size();
    return true;
  }
  bool Malformed(std::string_view token) {
    malformed_ = "malformed number " + Quote(token);
    return false;
  }

  std::string_view data_;
  size_t pos_ = 0;
  bool ascii_;
  bool swap_;
  std::string malformed_;
};

absl::Status PlyReadError(const PlyElement& element, uint64_t item, const PlyProperty& property,
                          const PlyDataReader& reader) {
  return absl::InvalidArgumentError(absl::StrCat("PLY: ", element.name, " ", item, " property '",
                                                 property.name, "': ", reader.Problem()));
}

// CheckPlyCounts bounds every element count by the bytes after the header:
// each instance needs at least its fixed-size fields (binary) or one
// character plus a separator per property (ascii).
absl::Status CheckPlyCounts(const PlyHeader& header, size_t data_bytes) {
  const bool ascii = header.encoding == PlyEncoding::kAscii;
  // Bytes available; ascii's final token needs no separator.
  const uint64_t budget = static_cast<uint64_t>(data_bytes) + (ascii ? 1 : 0);
  uint64_t needed = 0;
  for (const PlyElement& element : header.elements) {
    uint64_t min_bytes = 0;
    for (const PlyProperty& p : element.properties) {
      min_bytes += ascii ? 2 : PlyTypeSize(p.is_list ? p.count_type : p.type);
    }
    if (min_bytes == 0) continue;
    if (element.count > (budget - std::min(needed, budget)) / min_bytes) {
      return absl::InvalidArgumentError(absl::StrCat(
          "PLY: the header declares ", element.count, " '", element.name,
          "' elements, more than the ", data_bytes, " bytes of data after the header can hold"));
    }
    needed += element.count * min_bytes;
  }
  return absl::OkStatus();
}

absl::StatusOr<Mesh> ReadPly(std::string_view bytes) {
  BLENDSEG_ASSIGN_OR_RETURN(const PlyHeader header, ParsePlyHeader(bytes));
  const std::string_view data = bytes.substr(header.data_offset);
  BLENDSEG_RETURN_IF_ERROR(CheckPlyCounts(header, data.size()));

  PlyDataReader reader(data, header.encoding);
  Mesh mesh;
  bool have_vertices = false;
  for (const PlyElement& element : header.elements) {
    const std::vector<PlyProperty>& props = element.properties;
    if (element.name == "vertex") {
      have_vertices = true;
      if (element.count > static_cast<uint64_t>(kMaxIndex)) {
        return absl::InvalidArgumentError(
            absl::StrCat("PLY: ", element.count, " vertices is more than this reader supports"));
      }
      int slot[3] = {-1, -1, -1};
      static constexpr const char* kAxes[3] = {"x", "y", "z"};
      for (size_t j = 0; j < props.size(); ++j) {
        for (int a = 0; a < 3; ++a) {
          if (props[j].name == kAxes[a] && slot[a] < 0) {
            if (props[j].is_list) {
              return absl::InvalidArgumentError(
                  absl::StrCat("PLY: vertex property '", kAxes[a], "' is a list"));
            }
            slot[a] = static_cast<int>(j);
          }
        }
      }
      for (int a = 0; a < 3; ++a) {
        if (slot[a] < 0) {
          return absl::InvalidArgumentError(
              absl::StrCat("PLY: the vertex element has no property '", kAxes[a], "'"));
        }
      }
      // Role of each property: 0..2 = x/y/z, -1 = skipped.
      std::vector<int> role(props.size(), -1);
      for (int a = 0; a < 3; ++a) role[slot[a]] = a;
      mesh.positions.resize(static_cast<size_t>(element.count));
      for (uint64_t i = 0; i < element.count; ++i) {
        Eigen::Vector3d& p = mesh.positions[static_cast<size_t>(i)];
        for (size_t j = 0; j < props.size(); ++j) {
          const bool ok = role[j] >= 0 ? reader.ReadDouble(props[j].type, &p[role[j]])
                                       : reader.SkipProperty(props[j]);
          if (!ok) return PlyReadError(element, i, props[j], reader);
        }
      }
    } else if (element.name == "face") {
      int index_slot = -1;
      for (size_t j = 0; j < props.size() && index_slot < 0; ++j) {
        if (props[j].name == "vertex_indices" || props[j].name == "vertex_index") {
          index_slot = static_cast<int>(j);
        }
      }
      if (index_slot < 0) {
        return absl::InvalidArgumentError(
            "PLY: the face element has no 'vertex_indices' (or 'vertex_index') property");
      }
      const PlyProperty& index_prop = props[index_slot];
      if (!index_prop.is_list || !IsIntegerType(index_prop.type)) {
        return absl::InvalidArgumentError(absl::StrCat(
            "PLY: face property '", index_prop.name, "' must be a list of an integer type"));
      }
      if (element.count > static_cast<uint64_t>(kMaxIndex)) {
        return absl::InvalidArgumentError(
            absl::StrCat("PLY: ", element.count, " faces is more than this reader supports"));
      }
      mesh.faces.resize(static_cast<size_t>(element.count));
      for (uint64_t i = 0; i < element.count; ++i) {
        for (size_t j = 0; j < props.size(); ++j) {
          if (static_cast<int>(j) != index_slot) {
            if (!reader.SkipProperty(props[j])) return PlyReadError(element, i, props[j], reader);
            continue;
          }
          int64_t corners = 0;
          if (!reader.ReadInt(index_prop.count_type, &corners)) {
            return PlyReadError(element, i, props[j], reader);
          }
          if (corners != 3) return CornerCountError("PLY", static_cast<int64_t>(i), corners);
          Triangle& t = mesh.faces[static_cast<size_t>(i)];
          for (int k = 0; k < 3; ++k) {
            int64_t v = 0;
            if (!reader.ReadInt(index_prop.type, &v)) {
              return PlyReadError(element, i, props[j], reader);
            }
            if (v < 0 || v > kMaxIndex) {
              return absl::InvalidArgumentError(absl::StrCat("PLY: face ", i, " corner ", k,
                                                             " has invalid vertex index ", v));
            }
            t[k] = static_cast<int32_t>(v);
          }
        }
      }
    } else if (!props.empty()) {
      bool fixed_size = !reader.ascii();
      uint64_t size = 0;
      for (const PlyProperty& p : props) {
        fixed_size = fixed_size && !p.is_list;
        size += PlyTypeSize(p.type);
      }
      if (fixed_size) {
        // CheckPlyCounts bounded count * size by the data size.
        if (!reader.SkipBytes(element.count * size)) {
          return absl::InvalidArgumentError(
              absl::StrCat("PLY: the data ends inside element '", element.name, "'"));
        }
        continue;
      }
      for (uint64_t i = 0; i < element.count; ++i) {
        for (const PlyProperty& p : props) {
          if (!reader.SkipProperty(p)) return PlyReadError(element, i, p, reader);
        }
      }
    }
  }
  if (!have_vertices) return absl::InvalidArgumentError("PLY: the file has no vertex element");
  BLENDSEG_RETURN_IF_ERROR(CheckFaceIndices(mesh, "PLY"));
  return mesh;
}

// ---------------------------------------------------------------- OBJ read

absl::StatusOr<Mesh> ReadObj(std::string_view bytes) {
  Mesh mesh;
  LineReader lines(bytes);
  std::string_view line;
  std::string_view token;
  while (lines.Next(&line)) {
    std::string_view rest = StripComment(line);
    if (!NextToken(&rest, &token)) continue;
    if (token == "v") {
      Eigen::Vector3d p;
      for (int a = 0; a < 3; ++a) {
        std::string_view number;
        if (!NextToken(&rest, &number) || !ParseDouble(number, &p[a])) {
          return absl::InvalidArgumentError(absl::StrCat(
              "OBJ line ", lines.line_number(), ": expected 3 numbers after 'v'",
              number.empty() ? std::string() : absl::StrCat(", got ", Quote(number))));
        }
      }
      mesh.positions.push_back(p);
    } else if (token == "f") {
      const int64_t face = static_cast<int64_t>(mesh.faces.size());
      const int64_t num_vertices = static_cast<int64_t>(mesh.positions.size());
      Triangle t{};
      int64_t corners = 0;
      while (NextToken(&rest, &token)) {
        const std::string_view index_text = token.substr(0, token.find('/'));
        int64_t index = 0;
        if (!ParseInt64(index_text, &index) || index == 0) {
          return absl::InvalidArgumentError(absl::StrCat("OBJ line ", lines.line_number(),
                                                         ": malformed face corner ", Quote(token)));
        }
        // Negative indices count back from the last vertex defined so far.
        const int64_t resolved = index < 0 ? num_vertices + index : index - 1;
        if (resolved < 0 || resolved > kMaxIndex) {
          return absl::InvalidArgumentError(absl::StrCat(
              "OBJ line ", lines.line_number(), ": face ", face, " corner ", corners,
              " index ", index, " is out of range (", num_vertices, " vertices so far)"));
        }
        if (corners < 3) t[corners] = static_cast<int32_t>(resolved);
        ++corners;
      }
      if (corners != 3) return CornerCountError("OBJ", face, corners);
      mesh.faces.push_back(t);
    }
    // Normals, texture coordinates, groups, materials etc. are ignored.
  }
  BLENDSEG_RETURN_IF_ERROR(CheckFaceIndices(mesh, "OBJ"));
  return mesh;
}

// ---------------------------------------------------------------- OFF read

// NextDataLine returns the next line that is not blank once '#' comments
// are removed.
bool NextDataLine(LineReader* lines, std::string_view* line) {
  while (lines->Next(line)) {
    *line = StripComment(*line);
    if (!IsBlankLine(*line)) return true;
  }
  return false;
}

absl::StatusOr<Mesh> ReadOff(std::string_view bytes) {
  LineReader lines(bytes);
  std::string_view line, token;
  if (!NextDataLine(&lines, &line) || !NextToken(&line, &token)) {
    return absl::InvalidArgumentError("OFF: the file is empty");
  }
  // Header keyword: [ST][C][N][4][n]OFF.
  std::string_view keyword = token;
  if (keyword.size() < 3 || keyword.substr(keyword.size() - 3) != "OFF") {
    return absl::InvalidArgumentError(
        absl::StrCat("OFF: not an OFF file (first keyword ", Quote(token), ")"));
  }
  std::string_view prefix = keyword.substr(0, keyword.size() - 3);
  if (prefix.substr(0, 2) == "ST") prefix.remove_prefix(2);
  if (!prefix.empty() && prefix[0] == 'C') prefix.remove_prefix(1);
  if (!prefix.empty() && prefix[0] == 'N') prefix.remove_prefix(1);
  if (!prefix.empty() && (prefix[0] == '4' || prefix[0] == 'n')) {
    return absl::UnimplementedError(
        absl::StrCat("OFF: ", Quote(keyword), " (4-D or n-D vertices) is not supported"));
  }
  if (!prefix.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("OFF: not an OFF file (first keyword ", Quote(token), ")"));
  }
  // Counts follow on the same line or on the next data line.
  std::string_view counts = line;
  if (IsBlankLine(counts)) {
    if (!NextDataLine(&lines, &counts)) {
      return absl::InvalidArgumentError("OFF: the file ends before the vertex and face counts");
    }
  }
  int64_t num_vertices = 0, num_faces = 0;
  std::string_view t1, t2;
  if (!NextToken(&counts, &t1)) {
    return absl::InvalidArgumentError("OFF: expected '<vertices> <faces> <edges>' counts");
  }
  if (t1 == "BINARY") {
    return absl::UnimplementedError("OFF: binary OFF is not supported");
  }
  if (!ParseInt64(t1, &num_vertices) || !NextToken(&counts, &t2) ||
      !ParseInt64(t2, &num_faces) || num_vertices < 0 || num_faces < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "OFF line ", lines.line_number(), ": expected non-negative '<vertices> <faces> <edges>' counts"));
  }
  if (num_vertices > kMaxIndex || num_faces > kMaxIndex) {
    return absl::InvalidArgumentError(absl::StrCat("OFF: the header declares ", num_vertices,
                                                   " vertices and ", num_faces,
                                                   " faces, more than this reader supports"));
  }
  // The shortest vertex line is "0 0 0\n" (6 bytes), the shortest face line
  // "3 0 0 0\n" (8 bytes); the last line may lack its '\n'.
  const uint64_t min_bytes =
      static_cast<uint64_t>(num_vertices) * 6 + static_cast<uint64_t>(num_faces) * 8;
  if (min_bytes > lines.remaining() + 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "OFF: the header declares ", num_vertices, " vertices and ", num_faces,
        " faces, more than the ", lines.remaining(), " bytes after the header can hold"));
  }
  Mesh mesh;
  mesh.positions.resize(static_cast<size_t>(num_vertices));
  for (int64_t i = 0; i < num_vertices; ++i) {
    if (!NextDataLine(&lines, &line)) {
      return absl::InvalidArgumentError(
          absl::StrCat("OFF: the file ends at vertex ", i, " of ", num_vertices));
    }
    for (int a = 0; a < 3; ++a) {
      if (!NextToken(&line, &token) || !ParseDouble(token, &mesh.positions[i][a])) {
        return absl::InvalidArgumentError(absl::StrCat("OFF line ", lines.line_number(),
                                                       ": vertex ", i, " needs 3 numbers"));
      }
    }
  }
  mesh.faces.resize(static_cast<size_t>(num_faces));
  for (int64_t f = 0; f < num_faces; ++f) {
    if (!NextDataLine(&lines, &line)) {
      return absl::InvalidArgumentError(
          absl::StrCat("OFF: the file ends at face ", f, " of ", num_faces));
    }
    int64_t corners = 0;
    if (!NextToken(&line, &token) || !ParseInt64(token, &corners)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "OFF line ", lines.line_number(), ": face ", f, " does not start with a corner count"));
    }
    if (corners != 3) return CornerCountError("OFF", f, corners);
    for (int k = 0; k < 3; ++k) {
      int64_t v = 0;
      if (!NextToken(&line, &token) || !ParseInt64(token, &v)) {
        return absl::InvalidArgumentError(absl::StrCat("OFF line ", lines.line_number(),
                                                       ": face ", f, " needs 3 vertex indices"));
      }
      if (v < 0 || v > kMaxIndex) {
        return absl::InvalidArgumentError(absl::StrCat("OFF: face ", f, " corner ", k,
                                                       " has invalid vertex index ", v));
      }
      mesh.faces[f][k] = static_cast<int32_t>(v);
    }
    // Anything after the indices (a face colour) is ignored.
  }
  BLENDSEG_RETURN_IF_ERROR(CheckFaceIndices(mesh, "OFF"));
  return mesh;
}

// ---------------------------------------------------------------- STL read

constexpr size_t kStlHeaderBytes = 84;
constexpr size_t kStlTriangleBytes = 50;

bool StartsWithSolid(std::string_view bytes) {
  size_t i = 0;
  while (i < bytes.size() && IsSpace(bytes[i])) ++i;
  return EqualsIgnoreCase(bytes.substr(i, 5), "solid");
}

absl::StatusOr<Mesh> ReadBinaryStl(std::string_view bytes, uint64_t num_triangles) {
  Mesh mesh;
  mesh.positions.resize(static_cast<size_t>(num_triangles) * 3);
  mesh.faces.resize(static_cast<size_t>(num_triangles));
  const bool swap = !kHostIsLittleEndian;
  const char* p = bytes.data() + kStlHeaderBytes;
  for (size_t f = 0; f < num_triangles; ++f, p += kStlTriangleBytes) {
    for (int k = 0; k < 3; ++k) {
      const char* q = p + 12 + 12 * k;  // after the facet normal
      Eigen::Vector3d& v = mesh.positions[3 * f + k];
      for (int a = 0; a < 3; ++a) v[a] = Load<float>(q + 4 * a, swap);
      mesh.faces[f][k] = static_cast<int32_t>(3 * f + k);
    }
  }
  return mesh;
}

// ExpectKeyword takes the next token and checks it is `keyword` (any case).
absl::Status ExpectKeyword(std::string_view* text, std::string_view keyword, int64_t facet) {
  std::string_view token;
  if (!NextToken(text, &token)) {
    return absl::InvalidArgumentError(absl::StrCat("STL: the file ends in facet ", facet,
                                                   " where '", Sv(keyword), "' was expected"));
  }
  if (!EqualsIgnoreCase(token, keyword)) {
    return absl::InvalidArgumentError(absl::StrCat("STL: facet ", facet, ": expected '",
                                                   Sv(keyword), "', got ", Quote(token)));
  }
  return absl::OkStatus();
}

absl::Status ReadStlNumbers(std::string_view* text, int64_t facet, const char* what, double* out) {
  for (int a = 0; a < 3; ++a) {
    std::string_view token;
    if (!NextToken(text, &token) || !ParseDouble(token, &out[a])) {
      return absl::InvalidArgumentError(
          absl::StrCat("STL: facet ", facet, ": ", what, " needs 3 numbers",
                       token.empty() ? std::string() : absl::StrCat(", got ", Quote(token))));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<Mesh> ReadAsciiStl(std::string_view bytes) {
  Mesh mesh;
  std::string_view text = bytes;
  std::string_view token;
  bool in_solid = false;
  bool saw_solid = false;
  while (true) {
    if (!in_solid) {
      if (!NextToken(&text, &token)) break;
      if (!EqualsIgnoreCase(token, "solid")) {
        return absl::InvalidArgumentError(
            absl::StrCat("STL: expected 'solid', got ", Quote(token)));
      }
      // The solid's name runs to the end of the line.
      const size_t nl = text.find('\n');
      text = nl == std::string_view::npos ? std::string_view() : text.substr(nl + 1);
      in_solid = true;
      saw_solid = true;
      continue;
    }
    const int64_t facet = static_cast<int64_t>(mesh.faces.size());
    if (!NextToken(&text, &token)) {
      return absl::InvalidArgumentError(
          absl::StrCat("STL: the file ends after ", facet, " facets without 'endsolid'"));
    }
    if (EqualsIgnoreCase(token, "endsolid")) {
      const size_t nl = text.find('\n');
      text = nl == std::string_view::npos ? std::string_view() : text.substr(nl + 1);
      in_solid = false;
      continue;
    }
    if (!EqualsIgnoreCase(token, "facet")) {
      return absl::InvalidArgumentError(
          absl::StrCat("STL: expected 'facet' or 'endsolid', got ", Quote(token)));
    }
    double normal[3];
    BLENDSEG_RETURN_IF_ERROR(ExpectKeyword(&text, "normal", facet));
    BLENDSEG_RETURN_IF_ERROR(ReadStlNumbers(&text, facet, "normal", normal));
    BLENDSEG_RETURN_IF_ERROR(ExpectKeyword(&text, "outer", facet));
    BLENDSEG_RETURN_IF_ERROR(ExpectKeyword(&text, "loop", facet));
    int64_t corners = 0;
    Triangle t{};
    while (true) {
      if (!NextToken(&text, &token)) {
        return absl::InvalidArgumentError(
            absl::StrCat("STL: the file ends inside facet ", facet));
      }
      if (EqualsIgnoreCase(token, "endloop")) break;
      if (!EqualsIgnoreCase(token, "vertex")) {
        return absl::InvalidArgumentError(absl::StrCat(
            "STL: facet ", facet, ": expected 'vertex' or 'endloop', got ", Quote(token)));
      }
      double xyz[3];
      BLENDSEG_RETURN_IF_ERROR(ReadStlNumbers(&text, facet, "vertex", xyz));
      if (corners < 3) {
        t[corners] = static_cast<int32_t>(mesh.positions.size());
        mesh.positions.emplace_back(xyz[0], xyz[1], xyz[2]);
      }
      ++corners;
    }
    if (corners != 3) return CornerCountError("STL", facet, corners);
    BLENDSEG_RETURN_IF_ERROR(ExpectKeyword(&text, "endfacet", facet));
    if (mesh.faces.size() >= static_cast<size_t>(kMaxIndex / 3)) {
      return absl::InvalidArgumentError("STL: more facets than this reader supports");
    }
    mesh.faces.push_back(t);
  }
  if (!saw_solid) return absl::InvalidArgumentError("STL: the file is empty");
  return mesh;
}

absl::StatusOr<Mesh> ReadStl(std::string_view bytes) {
  if (bytes.size() >= kStlHeaderBytes) {
    const uint64_t n = Load<uint32_t>(bytes.data() + 80, !kHostIsLittleEndian);
    const uint64_t expected = kStlHeaderBytes + kStlTriangleBytes * n;
    if (expected == bytes.size()) {
      if (n > static_cast<uint64_t>(kMaxIndex / 3)) {
        return absl::InvalidArgumentError(
            absl::StrCat("STL: ", n, " triangles is more than this reader supports"));
      }
      return ReadBinaryStl(bytes, n);
    }
    if (!StartsWithSolid(bytes)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "STL: binary header declares ", n, " triangles (", expected, " bytes) but the file has ",
          bytes.size(), " bytes, and it is not ascii STL (no leading 'solid')"));
    }
    return ReadAsciiStl(bytes);
  }
  if (StartsWithSolid(bytes)) return ReadAsciiStl(bytes);
  return absl::InvalidArgumentError(absl::StrCat("STL: ", bytes.size(),
                                                 " bytes is too short for binary STL (84 bytes "
                                                 "at least) and it is not ascii STL"));
}

// ---------------------------------------------------------------- writers

absl::Status CheckPropertyName(const std::string& name, absl::flat_hash_set<std::string>* seen) {
  if (name.empty()) return absl::InvalidArgumentError("PLY property name is empty");
  for (char c : name) {
    if (IsSpace(c) || c < 0x21 || c > 0x7e) {
      return absl::InvalidArgumentError(
          absl::StrCat("PLY property name ", Quote(name), " has a blank or non-printable character"));
    }
  }
  if (!seen->insert(name).second) {
    return absl::InvalidArgumentError(absl::StrCat("PLY property name ", Quote(name),
                                                   " is used twice (or clashes with a built-in one)"));
  }
  return absl::OkStatus();
}

void AppendFloat3(const Eigen::Vector3d& p, std::string* out) {
  for (int a = 0; a < 3; ++a) AppendLittleEndian(static_cast<float>(p[a]), out);
}

absl::StatusOr<std::string> WritePly(const Mesh& mesh, const PlyFaceProperties& properties) {
  BLENDSEG_RETURN_IF_ERROR(CheckFaceIndices(mesh, "mesh"));
  const size_t nf = mesh.faces.size();
  if (!properties.colors.empty() && properties.colors.size() != nf) {
    return absl::InvalidArgumentError(absl::StrCat("PLY face colours: ", properties.colors.size(),
                                                   " colours for ", nf, " faces"));
  }
  absl::flat_hash_set<std::string> names = {"vertex_indices"};
  if (!properties.colors.empty()) names.insert({"red", "green", "blue"});
  for (const auto& [name, values] : properties.int_properties) {
    BLENDSEG_RETURN_IF_ERROR(CheckPropertyName(name, &names));
    if (values.size() != nf) {
      return absl::InvalidArgumentError(absl::StrCat("PLY face property '", name, "': ",
                                                     values.size(), " values for ", nf, " faces"));
    }
  }
  std::string out = absl::StrCat("ply\nformat binary_little_endian 1.0\ncomment blendseg\n",
                                 "element vertex ", mesh.positions.size(),
                                 "\nproperty float x\nproperty float y\nproperty float z\n",
                                 "element face ", nf, "\nproperty list uchar int vertex_indices\n");
  if (!properties.colors.empty()) {
    out += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  }
  for (const auto& property : properties.int_properties) {
    absl::StrAppend(&out, "property int ", property.first, "\n");
  }
  out += "end_header\n";
  const size_t face_bytes = 13 + (properties.colors.empty() ? 0 : 3) +
                            4 * properties.int_properties.size();
  out.reserve(out.size() + 12 * mesh.positions.size() + face_bytes * nf);
  for (const Eigen::Vector3d& p : mesh.positions) AppendFloat3(p, &out);
  for (size_t f = 0; f < nf; ++f) {
    out.push_back(3);
    for (int k = 0; k < 3; ++k) AppendLittleEndian(mesh.faces[f][k], &out);
    if (!properties.colors.empty()) {
      out.append(reinterpret_cast<const char*>(properties.colors[f].data()), 3);
    }
    for (const auto& property : properties.int_properties) {
      AppendLittleEndian(property.second[f], &out);
    }
  }
  return out;
}

std::string WriteObj(const Mesh& mesh) {
  std::string out = "# blendseg\n";
  out.reserve(mesh.positions.size() * 40 + mesh.faces.size() * 24);
  for (const Eigen::Vector3d& p : mesh.positions) {
    out += "v";
    for (int a = 0; a < 3; ++a) {
      out += ' ';
      AppendNumber(p[a], &out);
    }
    out += '\n';
  }
  for (const Triangle& t : mesh.faces) {
    out += "f";
    for (int k = 0; k < 3; ++k) {
      out += ' ';
      AppendNumber(static_cast<int64_t>(t[k]) + 1, &out);
    }
    out += '\n';
  }
  return out;
}

std::string WriteOff(const Mesh& mesh) {
  std::string out = absl::StrCat("OFF\n", mesh.positions.size(), " ", mesh.faces.size(), " 0\n");
  out.reserve(mesh.positions.size() * 40 + mesh.faces.size() * 24);
  for (const Eigen::Vector3d& p : mesh.positions) {
    for (int a = 0; a < 3; ++a) {
      if (a > 0) out += ' ';
      AppendNumber(p[a], &out);
    }
    out += '\n';
  }
  for (const Triangle& t : mesh.faces) {
    out += "3";
    for (int k = 0; k < 3; ++k) {
      out += ' ';
      AppendNumber(static_cast<int64_t>(t[k]), &out);
    }
    out += '\n';
  }
  return out;
}

absl::StatusOr<std::string> WriteStl(const Mesh& mesh) {
  if (mesh.faces.size() > std::numeric_limits<uint32_t>::max()) {
    return absl::InvalidArgumentError("binary STL holds at most 2^32-1 triangles");
  }
  std::string out(80, ' ');
  const char kTitle[] = "binary STL written by blendseg";
  std::memcpy(out.data(), kTitle, sizeof(kTitle) - 1);
  AppendLittleEndian(static_cast<uint32_t>(mesh.faces.size()), &out);
  out.reserve(kStlHeaderBytes + kStlTriangleBytes * mesh.faces.size());
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    AppendFloat3(FaceNormal(mesh, static_cast<int32_t>(f)), &out);
    for (int k = 0; k < 3; ++k) AppendFloat3(mesh.positions[mesh.faces[f][k]], &out);
    AppendLittleEndian(static_cast<uint16_t>(0), &out);
  }
  return out;
}

absl::StatusOr<std::string> ReadWholeFile(const std::string& path) {
  std::FILE* file = std::fopen(path.c_str(), "rb");
  if (file == nullptr) {
    const int error = errno;
    return absl::NotFoundError(
        absl::StrCat("cannot open '", path, "' for reading: ", std::strerror(error)));
  }
  std::string bytes;
  char chunk[1 << 16];
  while (true) {
    const size_t n = std::fread(chunk, 1, sizeof(chunk), file);
    bytes.append(chunk, n);
    if (n < sizeof(chunk)) break;
  }
  const bool failed = std::ferror(file) != 0;
  const int error = errno;
  std::fclose(file);
  if (failed) {
    return absl::NotFoundError(absl::StrCat("cannot read '", path, "': ", std::strerror(error)));
  }
  return bytes;
}

absl::Status WriteWholeFile(const std::string& path, const std::string& bytes) {
  std::FILE* file = std::fopen(path.c_str(), "wb");
  if (file == nullptr) {
    const int error = errno;
    return absl::ErrnoToStatus(error, absl::StrCat("cannot open '", path, "' for writing"));
  }
  const size_t written = std::fwrite(bytes.data(), 1, bytes.size(), file);
  const int write_error = errno;
  const bool closed = std::fclose(file) == 0;
  if (written != bytes.size() || !closed) {
    return absl::ErrnoToStatus(write_error != 0 ? write_error : EIO,
                               absl::StrCat("cannot write '", path, "'"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<MeshFormat> MeshFormatFromPath(std::string_view path) {
  const size_t slash = path.find_last_of('/');
  const std::string_view name = slash == std::string_view::npos ? path : path.substr(slash + 1);
  const size_t dot = name.find_last_of('.');
  if (dot == std::string_view::npos || dot + 1 == name.size()) {
    return absl::UnimplementedError(absl::StrCat(
        "'", Sv(path), "' has no file extension; use .ply, .obj, .off, .stl or .drc"));
  }
  const std::string_view ext = name.substr(dot + 1);
  if (EqualsIgnoreCase(ext, "ply")) return MeshFormat::kPly;
  if (EqualsIgnoreCase(ext, "obj")) return MeshFormat::kObj;
  if (EqualsIgnoreCase(ext, "off")) return MeshFormat::kOff;
  if (EqualsIgnoreCase(ext, "stl")) return MeshFormat::kStl;
  if (EqualsIgnoreCase(ext, "drc")) return MeshFormat::kDraco;
  return absl::UnimplementedError(absl::StrCat("unsupported mesh file extension '.", Sv(ext),
                                               "'; use .ply, .obj, .off, .stl or .drc"));
}

absl::StatusOr<Mesh> ReadMeshFromBuffer(std::string_view bytes, MeshFormat format) {
  try {
    switch (format) {
      case MeshFormat::kPly:
        return ReadPly(bytes);
      case MeshFormat::kObj:
        return ReadObj(bytes);
      case MeshFormat::kOff:
        return ReadOff(bytes);
      case MeshFormat::kStl:
        return ReadStl(bytes);
      case MeshFormat::kDraco:
        return DecodeDraco(bytes);
    }
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError(
        absl::StrCat("out of memory reading a ", bytes.size(), "-byte mesh"));
  }
  return absl::InvalidArgumentError("unknown mesh format");
}

absl::StatusOr<Mesh> ReadMeshFile(const std::string& path) {
  BLENDSEG_ASSIGN_OR_RETURN(const MeshFormat format, MeshFormatFromPath(path));
  BLENDSEG_ASSIGN_OR_RETURN(const std::string bytes, ReadWholeFile(path));
  absl::StatusOr<Mesh> mesh = ReadMeshFromBuffer(bytes, format);
  if (!mesh.ok()) {
    return absl::Status(mesh.status().code(),
                        absl::StrCat(path, ": ", mesh.status().message()));
  }
  return mesh;
}

absl::StatusOr<std::string> WritePlyToBuffer(const Mesh& mesh,
                                             const PlyFaceProperties& properties) {
  try {
    return WritePly(mesh, properties);
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError("out of memory writing PLY");
  }
}

absl::Status WritePlyFile(const std::string& path, const Mesh& mesh,
                          const PlyFaceProperties& properties) {
  BLENDSEG_ASSIGN_OR_RETURN(const std::string bytes, WritePlyToBuffer(mesh, properties));
  return WriteWholeFile(path, bytes);
}

absl::Status WritePolylinesPlyFile(const std::string& path, const PlyPolylines& polylines) {
  const size_t num_points = polylines.points.size();
  const size_t num_edges = polylines.edges.size();
  for (size_t e = 0; e < num_edges; ++e) {
    for (int k = 0; k < 2; ++k) {
      const int64_t v = polylines.edges[e][k];
      if (v < 0 || v >= static_cast<int64_t>(num_points)) {
        return absl::InvalidArgumentError(absl::StrCat("polyline edge ", e, " end ", k,
                                                       " refers to point ", v, " but there are ",
                                                       num_points, " points"));
      }
    }
  }
  absl::flat_hash_set<std::string> names = {"vertex1", "vertex2"};
  for (const auto& [name, values] : polylines.int_edge_properties) {
    BLENDSEG_RETURN_IF_ERROR(CheckPropertyName(name, &names));
    if (values.size() != num_edges) {
      return absl::InvalidArgumentError(absl::StrCat("PLY edge property '", name, "': ",
                                                     values.size(), " values for ", num_edges,
                                                     " edges"));
    }
  }
  std::string out;
  try {
    out = absl::StrCat("ply\nformat binary_little_endian 1.0\ncomment blendseg polylines\n",
                       "element vertex ", num_points,
                       "\nproperty float x\nproperty float y\nproperty float z\n", "element edge ",
                       num_edges, "\nproperty int vertex1\nproperty int vertex2\n");
    for (const auto& property : polylines.int_edge_properties) {
      absl::StrAppend(&out, "property int ", property.first, "\n");
    }
    out += "end_header\n";
    out.reserve(out.size() + 12 * num_points +
                (8 + 4 * polylines.int_edge_properties.size()) * num_edges);
    for (const Eigen::Vector3d& p : polylines.points) AppendFloat3(p, &out);
    for (size_t e = 0; e < num_edges; ++e) {
      AppendLittleEndian(polylines.edges[e][0], &out);
      AppendLittleEndian(polylines.edges[e][1], &out);
      for (const auto& property : polylines.int_edge_properties) {
        AppendLittleEndian(property.second[e], &out);
      }
    }
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError("out of memory writing polylines PLY");
  }
  return WriteWholeFile(path, out);
}

absl::StatusOr<std::string> WriteMeshToBuffer(const Mesh& mesh, MeshFormat format) {
  if (format == MeshFormat::kDraco) {
    DracoEncodeOptions options;
    options.position_quantization_bits = 0;
    options.preserve_order = true;
    return EncodeDraco(mesh, options);
  }
  BLENDSEG_RETURN_IF_ERROR(CheckFaceIndices(mesh, "mesh"));
  try {
    switch (format) {
      case MeshFormat::kPly:
        return WritePly(mesh, {});
      case MeshFormat::kObj:
        return WriteObj(mesh);
      case MeshFormat::kOff:
        return WriteOff(mesh);
      case MeshFormat::kStl:
        return WriteStl(mesh);
      case MeshFormat::kDraco:
        break;
    }
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError("out of memory writing a mesh");
  }
  return absl::InvalidArgumentError("unknown mesh format");
}

absl::Status WriteMeshFile(const std::string& path, const Mesh& mesh) {
  BLENDSEG_ASSIGN_OR_RETURN(const MeshFormat format, MeshFormatFromPath(path));
  BLENDSEG_ASSIGN_OR_RETURN(const std::string bytes, WriteMeshToBuffer(mesh, format));
  return WriteWholeFile(path, bytes);
}

}  // namespace blendseg
