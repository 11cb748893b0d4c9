// option_fields.h: every scalar field of an options message (e.g.
// blendseg.v1.SegmentOptions), found through the protobuf descriptor, and a
// way to set one to any value, so that tests and fuzz targets that go over
// "every option" cover a field added later without being edited.
#ifndef BLENDSEG_TESTS_TESTING_OPTION_FIELDS_H_
#define BLENDSEG_TESTS_TESTING_OPTION_FIELDS_H_

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>

namespace blendseg::testing {

// OptionField is one scalar field reached from the root message through
// `parents` (singular message fields), e.g. superfacets.lambda.
struct OptionField {
  std::vector<const google::protobuf::FieldDescriptor*> parents;
  const google::protobuf::FieldDescriptor* field = nullptr;
  std::string path;  // "superfacets.lambda"
};

namespace internal {
inline void CollectOptionFields(const google::protobuf::Descriptor* descriptor,
                                std::vector<const google::protobuf::FieldDescriptor*>* parents,
                                const std::string& prefix, std::vector<OptionField>* out) {
  using google::protobuf::FieldDescriptor;
  for (int i = 0; i < descriptor->field_count(); ++i) {
    const FieldDescriptor* field = descriptor->field(i);
    if (field->is_repeated()) continue;  // options are singular
    const std::string path = prefix.empty() ? field->name() : prefix + "." + field->name();
    if (field->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) {
      // Depth guard against recursive messages (options have none).
      if (parents->size() >= 8) continue;
      parents->push_back(field);
      CollectOptionFields(field->message_type(), parents, path, out);
      parents->pop_back();
    } else if (field->cpp_type() != FieldDescriptor::CPPTYPE_STRING) {
      out->push_back(OptionField{*parents, field, path});
    }
  }
}
}  // namespace internal

// OptionFieldsOf lists every non-repeated numeric, bool and enum field of
// `descriptor` and of its message fields, depth first in declaration order.
inline std::vector<OptionField> OptionFieldsOf(const google::protobuf::Descriptor* descriptor) {
  std::vector<OptionField> out;
  std::vector<const google::protobuf::FieldDescriptor*> parents;
  internal::CollectOptionFields(descriptor, &parents, "", &out);
  return out;
}

// SetOptionField sets `field` of `root` (whose type is the descriptor
// OptionFieldsOf was given) to `value`, converted to the field's type:
// integers saturate at the type's range (NaN becomes 0), bools are
// value != 0, enums take the number as is (open enums keep unknown numbers).
inline void SetOptionField(google::protobuf::Message* root, const OptionField& option,
                           double value) {
  using google::protobuf::FieldDescriptor;
  google::protobuf::Message* message = root;
  for (const FieldDescriptor* parent : option.parents) {
    message = message->GetReflection()->MutableMessage(message, parent);
  }
  const google::protobuf::Reflection* reflection = message->GetReflection();
  const FieldDescriptor* field = option.field;
  auto saturate = [value](auto lowest, auto highest) -> double {
    if (std::isnan(value)) return 0.0;
    if (value <= static_cast<double>(lowest)) return static_cast<double>(lowest);
    if (value >= static_cast<double>(highest)) return static_cast<double>(highest);
    return value;
  };
  switch (field->cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE: reflection->SetDouble(message, field, value); break;
    case FieldDescriptor::CPPTYPE_FLOAT:
      reflection->SetFloat(message, field, static_cast<float>(value));
      break;
    case FieldDescriptor::CPPTYPE_INT32:
    case FieldDescriptor::CPPTYPE_ENUM: {
      using L = std::numeric_limits<int32_t>;
      const double v = saturate(L::lowest(), L::max());
      // INT32_MAX is not exactly a double-rounded value; compare before casting.
      const int32_t i = v >= static_cast<double>(L::max()) ? L::max() : static_cast<int32_t>(v);
      if (field->cpp_type() == FieldDescriptor::CPPTYPE_ENUM) {
        reflection->SetEnumValue(message, field, i);
      } else {
        reflection->SetInt32(message, field, i);
      }
      break;
    }
    case FieldDescriptor::CPPTYPE_INT64: {
      using L = std::numeric_limits<int64_t>;
      const double v = saturate(L::lowest(), L::max());
      reflection->SetInt64(message, field,
                           v >= 9.2e18 ? L::max() : static_cast<int64_t>(v));
      break;
    }
    case FieldDescriptor::CPPTYPE_UINT32: {
      using L = std::numeric_limits<uint32_t>;
      const double v = saturate(0u, L::max());
      reflection->SetUInt32(message, field,
                            v >= static_cast<double>(L::max()) ? L::max() : static_cast<uint32_t>(v));
      break;
    }
    case FieldDescriptor::CPPTYPE_UINT64: {
      using L = std::numeric_limits<uint64_t>;
      const double v = saturate(uint64_t{0}, L::max());
      reflection->SetUInt64(message, field, v >= 1.8e19 ? L::max() : static_cast<uint64_t>(v));
      break;
    }
    case FieldDescriptor::CPPTYPE_BOOL: reflection->SetBool(message, field, value != 0.0); break;
    default: break;  // strings and messages are not listed by OptionFieldsOf
  }
}

// OptionFieldValue reads `option` of `root` as a double (bools 0/1, enums
// their number); 0 for a field whose parent message is unset.
inline double OptionFieldValue(const google::protobuf::Message& root, const OptionField& option) {
  using google::protobuf::FieldDescriptor;
  const google::protobuf::Message* message = &root;
  for (const FieldDescriptor* parent : option.parents) {
    message = &message->GetReflection()->GetMessage(*message, parent);
  }
  const google::protobuf::Reflection* r = message->GetReflection();
  const FieldDescriptor* field = option.field;
  switch (field->cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE: return r->GetDouble(*message, field);
    case FieldDescriptor::CPPTYPE_FLOAT: return r->GetFloat(*message, field);
    case FieldDescriptor::CPPTYPE_INT32: return r->GetInt32(*message, field);
    case FieldDescriptor::CPPTYPE_INT64: return static_cast<double>(r->GetInt64(*message, field));
    case FieldDescriptor::CPPTYPE_UINT32: return r->GetUInt32(*message, field);
    case FieldDescriptor::CPPTYPE_UINT64: return static_cast<double>(r->GetUInt64(*message, field));
    case FieldDescriptor::CPPTYPE_ENUM: return r->GetEnumValue(*message, field);
    case FieldDescriptor::CPPTYPE_BOOL: return r->GetBool(*message, field) ? 1.0 : 0.0;
    default: return 0.0;
  }
}

}  // namespace blendseg::testing

#endif  // BLENDSEG_TESTS_TESTING_OPTION_FIELDS_H_
