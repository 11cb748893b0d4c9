// option_path.h: `--option k=v` for the CLI. A key is the dotted proto field
// path of a field of blendseg.v1.SegmentOptions (e.g.
// "initial_labelling.sigma1"); it is resolved with protobuf reflection, so
// every option the proto declares is settable without code here.
#ifndef BLENDSEG_CLIENT_OPTION_PATH_H_
#define BLENDSEG_CLIENT_OPTION_PATH_H_

#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/message.h"

namespace blendseg::client {

// OptionField is one settable (non-message) field reachable from a root
// message type.
struct OptionField {
  std::string path;       // "initial_labelling.sigma1"
  std::string type_name;  // "double", "bool", "int32", "enum Foo", ...; "list of ..." if repeated
};

// ListOptionFields returns every scalar, enum and string field reachable from
// `descriptor` through singular message fields, as dotted paths in
// declaration order (depth-first). Recursive message types are followed at
// most 8 levels deep.
std::vector<OptionField> ListOptionFields(const google::protobuf::Descriptor* descriptor);

// SetOptionByPath parses `assignment` ("path=value") and sets that field of
// `root`, creating intermediate messages as needed. Values:
//  - double/float: a finite decimal number ("0.25", "1e-3");
//  - integers: decimal, range-checked for the field's type;
//  - bool: true/false, 1/0, yes/no, on/off (case-insensitive);
//  - enum: the value name ("STAGE_CURVATURE", case-insensitive, the type's
//    common prefix may be left out) or its number;
//  - string: the text as is;
//  - repeated fields: comma-separated values, which replace the field.
// Errors, all INVALID_ARGUMENT: no '=' or an empty path; an unknown field
// (the message lists every valid path); a path that descends into a
// non-message field or stops at a message field; a value that does not parse
// or is out of range for the field (the message names the field, its type
// and the value).
absl::Status SetOptionByPath(google::protobuf::Message* root, std::string_view assignment);

// OptionValue is one settable field of a message instance and its value as
// text ("2.5", "true", "STAGE_CURVATURE", a quoted string, a comma-separated
// list), or "(unset)" for an optional field that is not set.
struct OptionValue {
  std::string path;
  std::string value;
};

// ListOptionValues returns every path ListOptionFields(root's type) gives,
// with its value in `root` (e.g. GetServerInfo's default_options).
std::vector<OptionValue> ListOptionValues(const google::protobuf::Message& root);

// ValidOptionsText is the "valid options are: ..." list used in error
// messages and help: one "  path (type)" line per field.
std::string ValidOptionsText(const google::protobuf::Descriptor* descriptor);

}  // namespace blendseg::client

#endif  // BLENDSEG_CLIENT_OPTION_PATH_H_
