#include "option_path.h"

#include <cctype>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "json_writer.h"

namespace blendseg::client {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::EnumDescriptor;
using google::protobuf::EnumValueDescriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

constexpr int kMaxDepth = 8;

std::string FieldTypeName(const FieldDescriptor* field) {
  std::string name = field->cpp_type() == FieldDescriptor::CPPTYPE_ENUM
                         ? absl::StrCat("enum ", field->enum_type()->name())
                         : std::string(field->type_name());
  if (field->is_repeated()) name = absl::StrCat("comma-separated list of ", name);
  return name;
}

void CollectFields(const Descriptor* descriptor, const std::string& prefix, int depth,
                   std::vector<OptionField>* out) {
  for (int i = 0; i < descriptor->field_count(); ++i) {
    const FieldDescriptor* field = descriptor->field(i);
    const std::string path = prefix.empty() ? field->name() : absl::StrCat(prefix, ".", field->name());
    if (field->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) {
      // Repeated messages have no path syntax; maps are repeated messages.
      if (!field->is_repeated() && depth < kMaxDepth) {
        CollectFields(field->message_type(), path, depth + 1, out);
      }
      continue;
    }
    out->push_back(OptionField{path, FieldTypeName(field)});
  }
}

// EnumPrefix turns "PatchClass" into "PATCH_CLASS_", the proto style prefix of
// its value names.
std::string EnumPrefix(const EnumDescriptor* e) {
  std::string out;
  const std::string& name = e->name();
  for (size_t i = 0; i < name.size(); ++i) {
    const char c = name[i];
    if (i > 0 && std::isupper(static_cast<unsigned char>(c)) &&
        !std::isupper(static_cast<unsigned char>(name[i - 1]))) {
      out.push_back('_');
    }
    out.push_back(static_cast<char>(std::toupper(static_cast<unsigned char>(c))));
  }
  out.push_back('_');
  return out;
}

absl::Status BadValue(const FieldDescriptor* field, const std::string& path,
                      absl::string_view value, absl::string_view why) {
  return absl::InvalidArgumentError(absl::StrCat("option ", path, " (", FieldTypeName(field),
                                                 "): cannot use value '", value, "': ", why));
}

// SetOne sets (or, for a repeated field, adds) one parsed value.
absl::Status SetOne(Message* msg, const FieldDescriptor* field, const std::string& path,
                    absl::string_view text) {
  const Reflection* r = msg->GetReflection();
  const bool rep = field->is_repeated();
  const absl::string_view value = absl::StripAsciiWhitespace(text);
  switch (field->cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE: {
      double v = 0;
      if (!absl::SimpleAtod(value, &v)) return BadValue(field, path, text, "not a number");
      if (!std::isfinite(v)) return BadValue(field, path, text, "not a finite number");
      rep ? r->AddDouble(msg, field, v) : r->SetDouble(msg, field, v);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_FLOAT: {
      double v = 0;
      if (!absl::SimpleAtod(value, &v)) return BadValue(field, path, text, "not a number");
      if (!std::isfinite(v) || std::abs(v) > std::numeric_limits<float>::max()) {
        return BadValue(field, path, text, "not a finite float");
      }
      rep ? r->AddFloat(msg, field, static_cast<float>(v))
          : r->SetFloat(msg, field, static_cast<float>(v));
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_INT32: {
      int32_t v = 0;
      if (!absl::SimpleAtoi(value, &v)) {
        return BadValue(field, path, text, "not an integer in [-2^31, 2^31)");
      }
      rep ? r->AddInt32(msg, field, v) : r->SetInt32(msg, field, v);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_INT64: {
      int64_t v = 0;
      if (!absl::SimpleAtoi(value, &v)) {
        return BadValue(field, path, text, "not an integer in [-2^63, 2^63)");
      }
      rep ? r->AddInt64(msg, field, v) : r->SetInt64(msg, field, v);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_UINT32: {
      uint32_t v = 0;
      if (!absl::StartsWith(value, "-") && absl::SimpleAtoi(value, &v)) {
        rep ? r->AddUInt32(msg, field, v) : r->SetUInt32(msg, field, v);
        return absl::OkStatus();
      }
      return BadValue(field, path, text, "not an integer in [0, 2^32)");
    }
    case FieldDescriptor::CPPTYPE_UINT64: {
      uint64_t v = 0;
      if (!absl::StartsWith(value, "-") && absl::SimpleAtoi(value, &v)) {
        rep ? r->AddUInt64(msg, field, v) : r->SetUInt64(msg, field, v);
        return absl::OkStatus();
      }
      return BadValue(field, path, text, "not an integer in [0, 2^64)");
    }
    case FieldDescriptor::CPPTYPE_BOOL: {
      const std::string lower = absl::AsciiStrToLower(value);
      bool v = false;
      if (lower == "true" || lower == "1" || lower == "yes" || lower == "on") {
        v = true;
      } else if (lower == "false" || lower == "0" || lower == "no" || lower == "off") {
        v = false;
      } else {
        return BadValue(field, path, text, "expected true or false");
      }
      rep ? r->AddBool(msg, field, v) : r->SetBool(msg, field, v);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_ENUM: {
      const EnumDescriptor* e = field->enum_type();
      const EnumValueDescriptor* found = nullptr;
      int number = 0;
      if (absl::SimpleAtoi(value, &number)) {
        found = e->FindValueByNumber(number);
      } else {
        const std::string upper = absl::AsciiStrToUpper(value);
        found = e->FindValueByName(upper);
        if (found == nullptr) found = e->FindValueByName(EnumPrefix(e) + upper);
      }
      if (found == nullptr) {
        std::vector<std::string> names;
        for (int i = 0; i < e->value_count(); ++i) names.push_back(e->value(i)->name());
        return BadValue(field, path, text,
                        absl::StrCat("expected one of ", absl::StrJoin(names, ", ")));
      }
      rep ? r->AddEnum(msg, field, found) : r->SetEnum(msg, field, found);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_STRING: {
      // Strings keep their spaces.
      rep ? r->AddString(msg, field, std::string(text)) : r->SetString(msg, field, std::string(text));
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_MESSAGE:
      break;
  }
  return BadValue(field, path, text, "this field cannot be set from text");
}

std::string ScalarText(const Message& msg, const FieldDescriptor* field, int index) {
  const Reflection* r = msg.GetReflection();
  const bool rep = field->is_repeated();
  switch (field->cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE:
      return FormatJsonDouble(rep ? r->GetRepeatedDouble(msg, field, index)
                                  : r->GetDouble(msg, field));
    case FieldDescriptor::CPPTYPE_FLOAT:
      return FormatJsonDouble(rep ? r->GetRepeatedFloat(msg, field, index)
                                  : r->GetFloat(msg, field));
    case FieldDescriptor::CPPTYPE_INT32:
      return absl::StrCat(rep ? r->GetRepeatedInt32(msg, field, index) : r->GetInt32(msg, field));
    case FieldDescriptor::CPPTYPE_INT64:
      return absl::StrCat(rep ? r->GetRepeatedInt64(msg, field, index) : r->GetInt64(msg, field));
    case FieldDescriptor::CPPTYPE_UINT32:
      return absl::StrCat(rep ? r->GetRepeatedUInt32(msg, field, index)
                              : r->GetUInt32(msg, field));
    case FieldDescriptor::CPPTYPE_UINT64:
      return absl::StrCat(rep ? r->GetRepeatedUInt64(msg, field, index)
                              : r->GetUInt64(msg, field));
    case FieldDescriptor::CPPTYPE_BOOL:
      return (rep ? r->GetRepeatedBool(msg, field, index) : r->GetBool(msg, field)) ? "true"
                                                                                   : "false";
    case FieldDescriptor::CPPTYPE_ENUM:
      return (rep ? r->GetRepeatedEnum(msg, field, index) : r->GetEnum(msg, field))->name();
    case FieldDescriptor::CPPTYPE_STRING:
      return absl::StrCat("\"", rep ? r->GetRepeatedString(msg, field, index)
                                    : r->GetString(msg, field),
                          "\"");
    case FieldDescriptor::CPPTYPE_MESSAGE:
      break;
  }
  return "?";
}

void CollectValues(const Message& msg, const std::string& prefix, int depth,
                   std::vector<OptionValue>* out) {
  const Descriptor* descriptor = msg.GetDescriptor();
  const Reflection* r = msg.GetReflection();
  for (int i = 0; i < descriptor->field_count(); ++i) {
    const FieldDescriptor* field = descriptor->field(i);
    const std::string path = prefix.empty() ? field->name() : absl::StrCat(prefix, ".", field->name());
    if (field->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) {
      if (!field->is_repeated() && depth < kMaxDepth) {
        // GetMessage of an unset field is the default instance: its fields
        // list as unset / zero, like the paths ListOptionFields gives.
        CollectValues(r->GetMessage(msg, field), path, depth + 1, out);
      }
      continue;
    }
    std::string value;
    if (field->is_repeated()) {
      const int n = r->FieldSize(msg, field);
      for (int k = 0; k < n; ++k) absl::StrAppend(&value, k ? "," : "", ScalarText(msg, field, k));
    } else if (field->has_presence() && !r->HasField(msg, field)) {
      value = "(unset)";
    } else {
      value = ScalarText(msg, field, 0);
    }
    out->push_back(OptionValue{path, value});
  }
}

}  // namespace

std::vector<OptionValue> ListOptionValues(const Message& root) {
  std::vector<OptionValue> out;
  CollectValues(root, "", 0, &out);
  return out;
}

std::vector<OptionField> ListOptionFields(const Descriptor* descriptor) {
  std::vector<OptionField> out;
  CollectFields(descriptor, "", 0, &out);
  return out;
}

std::string ValidOptionsText(const Descriptor* descriptor) {
  std::string out;
  for (const OptionField& f : ListOptionFields(descriptor)) {
    absl::StrAppend(&out, "\n  ", f.path, " (", f.type_name, ")");
  }
  return out;
}

absl::Status SetOptionByPath(Message* root, std::string_view assignment_sv) {
  const absl::string_view assignment(assignment_sv.data(), assignment_sv.size());
  const Descriptor* root_descriptor = root->GetDescriptor();
  const size_t eq = assignment.find('=');
  if (eq == absl::string_view::npos) {
    return absl::InvalidArgumentError(
        absl::StrCat("option '", assignment, "' must have the form name=value; valid names are:",
                     ValidOptionsText(root_descriptor)));
  }
  const std::string path(absl::StripAsciiWhitespace(assignment.substr(0, eq)));
  const absl::string_view value = assignment.substr(eq + 1);
  if (path.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("option '", assignment, "' has no name before '='; valid names are:",
                     ValidOptionsText(root_descriptor)));
  }
  const std::vector<std::string> parts = absl::StrSplit(path, '.');
  // Work on a copy so that a failed assignment leaves `root` untouched (no
  // half-created intermediate messages, no partly replaced lists).
  std::unique_ptr<Message> scratch(root->New());
  scratch->CopyFrom(*root);
  Message* msg = scratch.get();
  for (size_t i = 0; i < parts.size(); ++i) {
    const Descriptor* d = msg->GetDescriptor();
    const FieldDescriptor* field = d->FindFieldByName(parts[i]);
    if (field == nullptr) {
      return absl::InvalidArgumentError(absl::StrCat("unknown option '", path,
                                                     "'; valid options are:",
                                                     ValidOptionsText(root_descriptor)));
    }
    const bool last = i + 1 == parts.size();
    const bool is_message = field->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE;
    if (!last) {
      if (!is_message || field->is_repeated()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "unknown option '", path, "': '", absl::StrJoin(parts.begin(), parts.begin() + i + 1, "."),
            "' is a ", FieldTypeName(field), ", not a group of options; valid options are:",
            ValidOptionsText(root_descriptor)));
      }
      msg = msg->GetReflection()->MutableMessage(msg, field);
      continue;
    }
    if (is_message) {
      return absl::InvalidArgumentError(absl::StrCat(
          "option '", path, "' is a group of options; set one of its fields; valid options are:",
          ValidOptionsText(root_descriptor)));
    }
    if (!field->is_repeated()) {
      const absl::Status status = SetOne(msg, field, path, value);
      if (!status.ok()) return status;
    } else {
      msg->GetReflection()->ClearField(msg, field);
      if (!value.empty()) {
        for (const absl::string_view item : absl::StrSplit(value, ',')) {
          const absl::Status status = SetOne(msg, field, path, item);
          if (!status.ok()) return status;
        }
      }
    }
  }
  root->CopyFrom(*scratch);
  return absl::OkStatus();
}

}  // namespace blendseg::client
