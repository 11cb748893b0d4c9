#include "cli.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <utility>

#include "absl/status/statusor.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "bench_command.h"
#include "client.h"
#include "edit_command.h"
#include "google/protobuf/text_format.h"
#include "load_command.h"
#include "mesh/mesh_io.h"
#include "option_path.h"
#include "pipeline/option_ranges.h"
#include "progress.h"
#include "result_json.h"
#include "segment_command.h"
#include "shapes/shapes.h"
#include "view_command.h"

namespace blendseg::client {
namespace {

// UsageError is a command-line problem: exit 2.
struct UsageError {
  std::string message;
};

// ParsedArgs is a subcommand's command line split into flags and
// positionals.
struct ParsedArgs {
  std::vector<std::string> positionals;
  std::map<std::string, std::vector<std::string>> values;  // --flag VALUE (repeatable)
  std::set<std::string> switches;                          // --flag

  std::optional<std::string> Get(const std::string& flag) const {
    const auto it = values.find(flag);
    if (it == values.end() || it->second.empty()) return std::nullopt;
    return it->second.back();
  }
  bool Has(const std::string& flag) const { return switches.count(flag) > 0; }
};

struct FlagSpec {
  std::set<std::string> value_flags;
  std::set<std::string> switch_flags;
};

std::optional<UsageError> Parse(const std::string& command, const std::vector<std::string>& args,
                                const FlagSpec& spec, ParsedArgs* parsed) {
  bool flags_done = false;
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& arg = args[i];
    if (flags_done || arg.size() < 2 || arg[0] != '-' || arg == "-") {
      parsed->positionals.push_back(arg);
      continue;
    }
    if (arg == "--") {
      flags_done = true;
      continue;
    }
    std::string name = arg;
    std::optional<std::string> inline_value;
    if (const size_t eq = arg.find('='); eq != std::string::npos) {
      name = arg.substr(0, eq);
      inline_value = arg.substr(eq + 1);
    }
    if (spec.switch_flags.count(name) > 0) {
      if (inline_value) return UsageError{absl::StrCat(name, " takes no value")};
      parsed->switches.insert(name);
      continue;
    }
    if (spec.value_flags.count(name) == 0) {
      std::vector<std::string> known(spec.value_flags.begin(), spec.value_flags.end());
      known.insert(known.end(), spec.switch_flags.begin(), spec.switch_flags.end());
      return UsageError{absl::StrCat("unknown flag ", name, " for '", command, "'",
                                     known.empty() ? "" : "; its flags are ",
                                     absl::StrJoin(known, ", "))};
    }
    if (inline_value) {
      parsed->values[name].push_back(*inline_value);
    } else if (i + 1 < args.size()) {
      parsed->values[name].push_back(args[++i]);
    } else {
      return UsageError{absl::StrCat(name, " needs a value")};
    }
  }
  return std::nullopt;
}

// ReadFlagFile reads the whole file a connection flag names.
absl::StatusOr<std::string> ReadFlagFile(const std::string& flag, const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    const int error = errno;
    const std::string message = absl::StrCat(flag, ": cannot open ", path, ": ",
                                             std::strerror(error));
    if (error == EACCES || error == EPERM) return absl::PermissionDeniedError(message);
    if (error == ENOENT || error == ENOTDIR) return absl::NotFoundError(message);
    return absl::InvalidArgumentError(message);
  }
  std::ostringstream content;
  content << in.rdbuf();
  if (in.bad()) return absl::DataLossError(absl::StrCat(flag, ": cannot read ", path));
  if (content.str().empty()) {
    return absl::InvalidArgumentError(absl::StrCat(flag, ": ", path, " is empty"));
  }
  return content.str();
}

// TokenFrom returns the first non-blank line of a token file or variable,
// trimmed; INVALID_ARGUMENT when there is none.
absl::StatusOr<std::string> TokenFrom(const std::string& source, const std::string& text) {
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    const absl::string_view token = absl::StripAsciiWhitespace(line);
    if (!token.empty()) return std::string(token);
  }
  return absl::InvalidArgumentError(absl::StrCat(source, " holds no token"));
}

// ConnectionSecurityFromArgs reads the TLS and token flags (and
// BLENDSEG_AUTH_TOKEN), including the files they name. Any TLS file or
// --tls-server-name implies --tls.
std::optional<UsageError> ConnectionSecurityFromArgs(const ParsedArgs& a, ConnectionOptions* c,
                                                     absl::Status* file_error) {
  if (a.Get("--tls-cert").has_value() != a.Get("--tls-key").has_value()) {
    return UsageError{"--tls-cert and --tls-key go together (the client certificate and its key)"};
  }
  TlsOptions& tls = c->tls;
  tls.enabled = a.Has("--tls");
  const std::pair<const char*, std::string*> pem_flags[] = {
      {"--tls-ca", &tls.root_certs_pem},
      {"--tls-cert", &tls.cert_chain_pem},
      {"--tls-key", &tls.private_key_pem}};
  for (const auto& [flag, target] : pem_flags) {
    const auto path = a.Get(flag);
    if (!path) continue;
    if (path->empty()) return UsageError{absl::StrCat(flag, " needs a FILE")};
    absl::StatusOr<std::string> pem = ReadFlagFile(flag, *path);
    if (!pem.ok()) {
      *file_error = pem.status();
      return std::nullopt;
    }
    *target = *std::move(pem);
    tls.enabled = true;
  }
  if (auto name = a.Get("--tls-server-name")) {
    if (name->empty()) return UsageError{"--tls-server-name needs a NAME"};
    tls.server_name_override = *name;
    tls.enabled = true;
  }

  std::optional<absl::StatusOr<std::string>> token;
  if (auto path = a.Get("--auth-token-file")) {
    if (path->empty()) return UsageError{"--auth-token-file needs a FILE"};
    absl::StatusOr<std::string> text = ReadFlagFile("--auth-token-file", *path);
    token = text.ok() ? TokenFrom(*path, *text) : text;
  } else if (const char* env = std::getenv("BLENDSEG_AUTH_TOKEN"); env != nullptr && *env) {
    token = TokenFrom("BLENDSEG_AUTH_TOKEN", env);
  }
  if (token.has_value()) {
    if (!token->ok()) {
      *file_error = token->status();
      return std::nullopt;
    }
    c->auth_token = **std::move(token);
  }
  return std::nullopt;
}

// Retries of an UNAVAILABLE call, unless --retries says otherwise.
constexpr int kDefaultRetries = 3;

// ConnectionFromArgs reads --server, --timeout, --lb and --retries.
std::optional<UsageError> ConnectionFromArgs(const ParsedArgs& a, ConnectionOptions* c) {
  if (auto server = a.Get("--server")) {
    if (server->empty()) return UsageError{"--server needs HOST:PORT"};
    c->target = *server;
  }
  if (auto timeout = a.Get("--timeout")) {
    double seconds = 0;
    if (!absl::SimpleAtod(*timeout, &seconds) || !std::isfinite(seconds) || seconds <= 0 ||
        seconds > 1e7) {
      return UsageError{absl::StrCat("--timeout must be a number of seconds > 0, got '", *timeout,
                                     "'")};
    }
    c->timeout = std::chrono::milliseconds(static_cast<int64_t>(std::ceil(seconds * 1000)));
  }
  if (auto lb = a.Get("--lb")) {
    if (*lb != "round_robin" && *lb != "pick_first") {
      return UsageError{absl::StrCat("--lb must be round_robin or pick_first, got '", *lb, "'")};
    }
    c->lb_policy = *lb;
  }
  c->retry.max_attempts = kDefaultRetries + 1;
  if (auto retries = a.Get("--retries")) {
    int n = 0;
    if (!absl::SimpleAtoi(*retries, &n) || n < 0 || n > 100) {
      return UsageError{absl::StrCat("--retries must be 0..100, got '", *retries, "'")};
    }
    c->retry.max_attempts = n + 1;
  }
  return std::nullopt;
}

std::optional<UsageError> QuantizationFromArgs(const ParsedArgs& a, int* bits) {
  if (auto q = a.Get("--quantization-bits")) {
    if (!absl::SimpleAtoi(*q, bits) || *bits < 0 || *bits > 30) {
      return UsageError{
          absl::StrCat("--quantization-bits must be 0 (lossless) or 1..30, got '", *q, "'")};
    }
  }
  return std::nullopt;
}

std::optional<UsageError> OptionsFromArgs(const ParsedArgs& a, v1::SegmentOptions* options) {
  const auto it = a.values.find("--option");
  if (it == a.values.end()) return std::nullopt;
  for (const std::string& assignment : it->second) {
    if (const absl::Status s = SetOptionByPath(options, assignment); !s.ok()) {
      return UsageError{std::string(s.message())};
    }
  }
  return std::nullopt;
}

const std::set<std::string> kConnectionFlags = {
    "--server",   "--timeout", "--lb",           "--tls-ca",
    "--tls-cert", "--tls-key", "--tls-server-name", "--auth-token-file", "--retries"};
const std::set<std::string> kConnectionSwitches = {"--tls"};

FlagSpec WithConnection(FlagSpec spec) {
  spec.value_flags.insert(kConnectionFlags.begin(), kConnectionFlags.end());
  spec.switch_flags.insert(kConnectionSwitches.begin(), kConnectionSwitches.end());
  return spec;
}

int ReportUsage(const CliStreams& s, const UsageError& e) {
  s.err << "error: " << e.message << "\nrun 'blendseg help' for usage\n";
  return kExitUsage;
}

int ReportFailure(const CliStreams& s, const absl::Status& status) {
  s.err << FormatError(status) << '\n';
  return kExitFailure;
}

// ConnectFlags fills `c` from every connection flag. On a problem it reports
// it and returns the exit code (2 for a bad flag, 1 for a file that cannot
// be read).
std::optional<int> ConnectFlags(const ParsedArgs& a, const CliStreams& s, ConnectionOptions* c) {
  if (auto e = ConnectionFromArgs(a, c)) return ReportUsage(s, *e);
  std::ostream* err = &s.err;
  c->on_retry = [err](const absl::Status& status, int attempt, std::chrono::milliseconds wait) {
    *err << "retrying after " << FormatError(status) << " (attempt " << attempt << "), in "
         << wait.count() << " ms\n";
  };
  absl::Status file_error;
  if (auto e = ConnectionSecurityFromArgs(a, c, &file_error)) return ReportUsage(s, *e);
  if (!file_error.ok()) return ReportFailure(s, file_error);
  return std::nullopt;
}

// WriteViewAndReport writes DIR/view.html (segment/edit --html, view).
int WriteViewAndReport(const std::string& dir, const CliStreams& s) {
  std::string warning;
  absl::StatusOr<std::string> html = WriteViewHtml(dir, &warning);
  if (!warning.empty()) s.err << "warning: " << warning << '\n';
  if (!html.ok()) return ReportFailure(s, html.status());
  s.out << "wrote    " << *html << '\n';
  return kExitOk;
}

int CmdView(const std::vector<std::string>& args, const CliStreams& s) {
  ParsedArgs a;
  if (auto e = Parse("view", args, {{"--png", "--size", "--page-options"}, {}}, &a)) {
    return ReportUsage(s, *e);
  }
  if (a.positionals.size() != 1) return ReportUsage(s, {"view needs exactly one result DIR"});
  SnapshotOptions snapshot;
  if (auto size = a.Get("--size")) {
    const std::vector<std::string> wh = absl::StrSplit(*size, 'x');
    if (wh.size() != 2 || !absl::SimpleAtoi(wh[0], &snapshot.width) ||
        !absl::SimpleAtoi(wh[1], &snapshot.height) || snapshot.width < 16 ||
        snapshot.width > 8192 || snapshot.height < 16 || snapshot.height > 8192) {
      return ReportUsage(s, {absl::StrCat("--size must be WxH (16..8192 each), got '", *size, "'")});
    }
  }
  snapshot.hash = a.Get("--page-options").value_or("");
  const auto png = a.Get("--png");
  if ((a.Get("--size") || !snapshot.hash.empty()) && !png) {
    return ReportUsage(s, {"--size and --page-options go with --png OUT.png"});
  }
  if (png) {
    snapshot.browser = FindHeadlessBrowser();
    // Before writing anything: a missing browser is the likely failure.
    if (snapshot.browser.empty()) return ReportFailure(s, SnapshotPage("", *png, snapshot));
  }
  if (const int code = WriteViewAndReport(a.positionals[0], s); code != kExitOk || !png) {
    return code;
  }
  const std::string html = (std::filesystem::path(a.positionals[0]) / "view.html").string();
  if (absl::Status st = SnapshotPage(html, *png, snapshot); !st.ok()) return ReportFailure(s, st);
  s.out << "wrote    " << *png << '\n';
  return kExitOk;
}

int CmdSegment(const std::vector<std::string>& args, const CliStreams& s) {
  ParsedArgs a;
  const FlagSpec spec = WithConnection(
      {{"--out", "--option", "--quantization-bits"},
       {"--face-initial-class", "--face-curvature", "--html"}});
  if (auto e = Parse("segment", args, spec, &a)) return ReportUsage(s, *e);
  if (a.positionals.size() != 1) {
    return ReportUsage(s, {"segment needs exactly one INPUT mesh file"});
  }
  SegmentCommandOptions options;
  options.input = a.positionals[0];
  const auto out = a.Get("--out");
  if (!out || out->empty()) return ReportUsage(s, {"segment needs --out DIR"});
  options.out_dir = *out;
  options.face_initial_class = a.Has("--face-initial-class");
  options.face_curvature = a.Has("--face-curvature");
  if (auto code = ConnectFlags(a, s, &options.connection)) return *code;
  if (auto e = QuantizationFromArgs(a, &options.quantization_bits)) return ReportUsage(s, *e);
  if (auto e = OptionsFromArgs(a, &options.options)) return ReportUsage(s, *e);

  ProgressDisplay display(s.err, s.err_is_terminal);
  absl::StatusOr<SegmentCommandResult> result = RunSegmentCommand(
      options, [&display](const v1::Progress& p) { display.OnProgress(p); });
  display.Finish();
  if (!result.ok()) return ReportFailure(s, result.status());
  PrintSegmentSummary(s.out, *result);
  return a.Has("--html") ? WriteViewAndReport(options.out_dir, s) : kExitOk;
}

// ParseNumber reads a finite double; false for anything else.
bool ParseNumber(const std::string& text, double* value) {
  return absl::SimpleAtod(text, value) && std::isfinite(*value);
}

// ProfileFromFlag parses --profile: "a:b" (radius a at t = 0 to b at t = 1,
// linear) or explicit samples "t0:r0,t1:r1,...".
std::optional<UsageError> ProfileFromFlag(
    const std::string& text, google::protobuf::RepeatedPtrField<v1::RadiusSample>* samples) {
  const UsageError bad{absl::StrCat(
      "--profile must be A:B (radius A at the start, B at the end) or T0:R0,T1:R1,... with "
      "radii > 0, got '",
      text, "'")};
  const std::vector<std::string> items = absl::StrSplit(text, ',');
  for (const std::string& item : items) {
    const std::vector<std::string> pair = absl::StrSplit(item, ':');
    double first = 0, second = 0;
    if (pair.size() != 2 || !ParseNumber(pair[0], &first) || !ParseNumber(pair[1], &second)) {
      return bad;
    }
    if (items.size() == 1) {
      // A:B, two radii.
      if (first <= 0 || second <= 0) return bad;
      v1::RadiusSample* start = samples->Add();
      start->set_t(0.0);
      start->set_radius(first);
      v1::RadiusSample* end = samples->Add();
      end->set_t(1.0);
      end->set_radius(second);
      return std::nullopt;
    }
    if (second <= 0) return bad;
    // t's range and order are the server's to check (it names the sample).
    v1::RadiusSample* sample = samples->Add();
    sample->set_t(first);
    sample->set_radius(second);
  }
  return std::nullopt;
}

// CheckOptionFlag checks a flag's value against the lib's range of the
// option it sets (the server's rule, pipeline/option_ranges.h), so that the
// CLI refuses it at once with the same message.
std::optional<UsageError> CheckOptionFlag(const char* flag, const char* field, double value) {
  const OptionRange* range = FindOptionRange(field);
  if (range == nullptr) return std::nullopt;  // the server's to check
  if (const absl::Status s = CheckOptionValue(*range, value); !s.ok()) {
    return UsageError{absl::StrCat(flag, ": ", s.message())};
  }
  return std::nullopt;
}

// EditRequestFromArgs fills the operation, --patches and the edit options
// of `request` from the flags of `blendseg edit`.
std::optional<UsageError> EditRequestFromArgs(const ParsedArgs& a, v1::EditRequest* request) {
  const char* const operations[] = {"--radius", "--scale", "--profile", "--add-blends"};
  std::vector<std::string> given;
  for (const char* flag : operations) {
    if (a.Get(flag)) given.emplace_back(flag);
  }
  if (a.Has("--sharpen")) given.emplace_back("--sharpen");
  if (given.size() != 1) {
    return UsageError{given.empty()
                          ? std::string("edit needs one of --radius R, --scale S, --profile A:B, "
                                        "--sharpen, --add-blends R")
                          : absl::StrCat("edit takes one operation, got ",
                                         absl::StrJoin(given, " and "))};
  }
  const std::string& operation = given[0];
  double value = 0;
  if (operation == "--radius" || operation == "--scale" || operation == "--add-blends") {
    const std::string text = *a.Get(operation);
    if (!ParseNumber(text, &value) || value <= 0) {
      return UsageError{absl::StrCat(operation, " must be a number > 0, got '", text, "'")};
    }
  }
  if (operation == "--radius") request->mutable_set_radius()->set_radius(value);
  if (operation == "--scale") request->mutable_scale_radius()->set_scale(value);
  if (operation == "--sharpen") request->mutable_sharpen();
  if (operation == "--profile") {
    if (auto e = ProfileFromFlag(*a.Get("--profile"),
                                 request->mutable_radius_profile()->mutable_samples())) {
      return e;
    }
  }
  if (operation == "--add-blends") request->mutable_add_blends()->set_radius(value);

  if (auto angle = a.Get("--sharp-angle")) {
    if (operation != "--add-blends") return UsageError{"--sharp-angle goes with --add-blends"};
    double degrees = 0;
    if (!ParseNumber(*angle, &degrees) || degrees <= 0 || degrees >= 180) {
      return UsageError{
          absl::StrCat("--sharp-angle must be in (0, 180) degrees, got '", *angle, "'")};
    }
    request->mutable_add_blends()->set_sharp_angle(degrees * 3.14159265358979323846 / 180.0);
  }
  if (auto patches = a.Get("--patches")) {
    if (operation == "--add-blends") {
      return UsageError{"--patches does not go with --add-blends (it blends every sharp edge)"};
    }
    for (const absl::string_view id_text : absl::StrSplit(*patches, ',')) {
      uint32_t id = 0;
      if (!absl::SimpleAtoi(id_text, &id)) {
        return UsageError{absl::StrCat("--patches must be patch ids like 6,7,12, got '", *patches,
                                       "'")};
      }
      request->add_patch_ids(id);
    }
  }
  if (auto factor = a.Get("--edge-length-factor")) {
    if (!ParseNumber(*factor, &value)) {
      return UsageError{absl::StrCat("--edge-length-factor must be a number, got '", *factor, "'")};
    }
    if (auto e = CheckOptionFlag("--edge-length-factor", "edit_options.edge_length_factor", value)) {
      return e;
    }
    request->mutable_edit_options()->set_edge_length_factor(value);
  }
  if (auto iterations = a.Get("--remesh-iterations")) {
    int n = 0;
    if (!absl::SimpleAtoi(*iterations, &n)) {
      return UsageError{
          absl::StrCat("--remesh-iterations must be an integer, got '", *iterations, "'")};
    }
    if (auto e = CheckOptionFlag("--remesh-iterations", "edit_options.remesh_iterations", n)) {
      return e;
    }
    request->mutable_edit_options()->set_remesh_iterations(n);
  }
  return std::nullopt;
}

int CmdEdit(const std::vector<std::string>& args, const CliStreams& s) {
  ParsedArgs a;
  const FlagSpec spec = WithConnection(
      {{"--out", "--option", "--quantization-bits", "--radius", "--scale", "--profile",
        "--add-blends", "--sharp-angle", "--patches", "--edge-length-factor",
        "--remesh-iterations"},
       {"--sharpen", "--html"}});
  if (auto e = Parse("edit", args, spec, &a)) return ReportUsage(s, *e);
  if (a.positionals.size() != 1) return ReportUsage(s, {"edit needs exactly one INPUT mesh file"});
  EditCommandOptions options;
  options.input = a.positionals[0];
  const auto out = a.Get("--out");
  if (!out || out->empty()) return ReportUsage(s, {"edit needs --out DIR"});
  options.out_dir = *out;
  if (auto e = EditRequestFromArgs(a, &options.request)) return ReportUsage(s, *e);
  if (auto code = ConnectFlags(a, s, &options.connection)) return *code;
  if (auto e = QuantizationFromArgs(a, &options.quantization_bits)) return ReportUsage(s, *e);
  if (auto e = OptionsFromArgs(a, options.request.mutable_options())) return ReportUsage(s, *e);

  ProgressDisplay display(s.err, s.err_is_terminal);
  absl::StatusOr<EditCommandResult> result = RunEditCommand(
      options, [&display](const v1::Progress& p) { display.OnProgress(p); });
  display.Finish();
  if (!result.ok()) return ReportFailure(s, result.status());
  PrintEditSummary(s.out, *result);
  return a.Has("--html") ? WriteViewAndReport(options.out_dir, s) : kExitOk;
}

int CmdInfo(const std::vector<std::string>& args, const CliStreams& s) {
  ParsedArgs a;
  if (auto e = Parse("info", args, WithConnection({{}, {"--textproto"}}), &a)) {
    return ReportUsage(s, *e);
  }
  if (!a.positionals.empty()) return ReportUsage(s, {"info takes no positional arguments"});
  ConnectionOptions connection;
  if (auto code = ConnectFlags(a, s, &connection)) return *code;
  absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(connection);
  if (!client.ok()) return ReportFailure(s, client.status());
  absl::StatusOr<v1::GetServerInfoResponse> info = (*client)->GetServerInfo();
  if (!info.ok()) return ReportFailure(s, info.status());
  if (a.Has("--textproto")) {
    std::string text;
    google::protobuf::TextFormat::PrintToString(*info, &text);
    s.out << text;
    return kExitOk;
  }
  const v1::ServerLimits& l = info->limits();
  s.out << "server    " << connection.target << '\n'
        << "version   " << info->version() << '\n'
        << "limits    max_message_bytes=" << l.max_message_bytes() << " max_faces=" << l.max_faces()
        << " workers=" << l.workers() << " max_queue=" << l.max_queue() << '\n';
  std::vector<std::string> stages;
  for (const int stage : info->stages()) stages.push_back(StageKey(static_cast<v1::Stage>(stage)));
  s.out << "stages    " << absl::StrJoin(stages, ", ") << '\n'
        << "default options (set with --option NAME=VALUE):\n";
  for (const OptionValue& v : ListOptionValues(info->default_options())) {
    s.out << "  " << v.path << " = " << v.value;
    // The accepted range, from the lib's table (enums and bools show their
    // names instead).
    const OptionRange* range = FindOptionRange(v.path);
    double number = 0;
    if (range != nullptr && absl::SimpleAtod(v.value, &number)) {
      s.out << "  range " << RangeText(*range);
    }
    s.out << '\n';
  }
  return kExitOk;
}

int CmdHealth(const std::vector<std::string>& args, const CliStreams& s) {
  ParsedArgs a;
  if (auto e = Parse("health", args, WithConnection({{"--service"}, {}}), &a)) {
    return ReportUsage(s, *e);
  }
  if (!a.positionals.empty()) return ReportUsage(s, {"health takes no positional arguments"});
  ConnectionOptions connection;
  if (auto code = ConnectFlags(a, s, &connection)) return *code;
  absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(connection);
  if (!client.ok()) return ReportFailure(s, client.status());
  const absl::Status status = (*client)->CheckHealth(a.Get("--service").value_or(""));
  if (!status.ok()) {
    s.out << connection.target << ": NOT SERVING (" << absl::StatusCodeToString(status.code())
          << ": " << status.message() << ")\n";
    return kExitFailure;
  }
  s.out << connection.target << ": SERVING\n";
  return kExitOk;
}

int CmdSample(const std::vector<std::string>& args, const CliStreams& s) {
  ParsedArgs a;
  if (auto e = Parse("sample", args, {{"--radius", "--edge-length", "--size"}, {}}, &a)) {
    return ReportUsage(s, *e);
  }
  if (a.positionals.size() != 1) return ReportUsage(s, {"sample needs exactly one OUT file"});
  const std::string path = a.positionals[0];
  RoundedBoxSpec spec;
  if (auto v = a.Get("--radius")) {
    if (!absl::SimpleAtod(*v, &spec.radius) || !std::isfinite(spec.radius) || spec.radius < 0) {
      return ReportUsage(s, {absl::StrCat("--radius must be a number >= 0, got '", *v, "'")});
    }
  }
  if (auto v = a.Get("--edge-length")) {
    if (!absl::SimpleAtod(*v, &spec.edge_length) || !std::isfinite(spec.edge_length) ||
        spec.edge_length <= 0) {
      return ReportUsage(s, {absl::StrCat("--edge-length must be a number > 0, got '", *v, "'")});
    }
  }
  if (auto v = a.Get("--size")) {
    const std::vector<std::string> parts = absl::StrSplit(*v, ',');
    bool ok = parts.size() == 3;
    for (int i = 0; ok && i < 3; ++i) {
      ok = absl::SimpleAtod(parts[i], &spec.size[i]) && std::isfinite(spec.size[i]) &&
           spec.size[i] > 0;
    }
    if (!ok) return ReportUsage(s, {absl::StrCat("--size must be X,Y,Z (> 0), got '", *v, "'")});
  }
  for (int i = 0; i < 3; ++i) {
    if (!(spec.size[i] > 2 * spec.radius)) {
      return ReportUsage(s, {absl::StrCat("--size must exceed 2 * radius (", 2 * spec.radius,
                                          ") along every axis")});
    }
  }
  // Rough face count: two triangles per edge_length^2 of surface.
  const Eigen::Vector3d& d = spec.size;
  const double area = 2 * (d.x() * d.y() + d.y() * d.z() + d.x() * d.z());
  if (area / (spec.edge_length * spec.edge_length) * 2 > 20e6) {
    return ReportUsage(s, {"--edge-length is too small: the sample would have over 20M faces"});
  }

  const LabelledMesh sample = MakeRoundedBox(spec);
  absl::Status status;
  if (absl::EndsWithIgnoreCase(path, ".ply")) {
    PlyFaceProperties props;
    std::vector<int32_t> cls(sample.face_patch.size());
    for (size_t f = 0; f < cls.size(); ++f) {
      const int32_t id = sample.face_patch[f];
      cls[f] = id >= 0 && static_cast<size_t>(id) < sample.patch_class.size()
                   ? static_cast<int32_t>(sample.patch_class[static_cast<size_t>(id)])
                   : 0;
    }
    props.int_properties.emplace_back("patch", sample.face_patch);
    props.int_properties.emplace_back("class", std::move(cls));
    status = WritePlyFile(path, sample.mesh, props);
  } else {
    status = WriteMeshFile(path, sample.mesh);
  }
  if (!status.ok()) return ReportFailure(s, status);
  s.out << "wrote " << path << ": rounded box " << spec.size.x() << " x " << spec.size.y() << " x "
        << spec.size.z() << ", fillet radius " << spec.radius << ", "
        << sample.mesh.num_faces() << " faces, " << sample.mesh.num_vertices() << " vertices, "
        << sample.patch_class.size() << " true patches\n";
  return kExitOk;
}

// BenchEditFromFlag parses bench's --edit OP: scale:S, radius:R, sharpen or
// add-blends:R.
std::optional<UsageError> BenchEditFromFlag(const std::string& text, v1::EditRequest* request) {
  const UsageError bad{absl::StrCat(
      "--edit must be scale:S, radius:R, sharpen or add-blends:R (S, R numbers > 0), got '", text,
      "'")};
  if (text == "sharpen") {
    request->mutable_sharpen();
    return std::nullopt;
  }
  const size_t colon = text.find(':');
  if (colon == std::string::npos) return bad;
  const std::string name = text.substr(0, colon);
  double value = 0;
  if (!ParseNumber(text.substr(colon + 1), &value) || value <= 0) return bad;
  if (name == "scale") {
    request->mutable_scale_radius()->set_scale(value);
  } else if (name == "radius") {
    request->mutable_set_radius()->set_radius(value);
  } else if (name == "add-blends") {
    request->mutable_add_blends()->set_radius(value);
  } else {
    return bad;
  }
  return std::nullopt;
}

int CmdBench(const std::vector<std::string>& args, const CliStreams& s) {
  ParsedArgs a;
  const FlagSpec spec =
      WithConnection({{"--repeat", "--json", "--option", "--quantization-bits", "--edit"}, {}});
  if (auto e = Parse("bench", args, spec, &a)) return ReportUsage(s, *e);
  BenchOptions options;
  options.inputs = a.positionals;
  if (options.inputs.empty()) return ReportUsage(s, {"bench needs at least one INPUT mesh file"});
  if (auto v = a.Get("--repeat")) {
    if (!absl::SimpleAtoi(*v, &options.repeat) || options.repeat < 1 || options.repeat > 1000) {
      return ReportUsage(s, {absl::StrCat("--repeat must be 1..1000, got '", *v, "'")});
    }
  }
  if (auto code = ConnectFlags(a, s, &options.connection)) return *code;
  if (auto e = QuantizationFromArgs(a, &options.quantization_bits)) return ReportUsage(s, *e);
  if (auto e = OptionsFromArgs(a, &options.options)) return ReportUsage(s, *e);
  if (auto op = a.Get("--edit")) {
    options.edit.emplace();
    if (auto e = BenchEditFromFlag(*op, &*options.edit)) return ReportUsage(s, *e);
  }

  absl::StatusOr<std::vector<BenchRow>> rows = RunBench(options, &s.err);
  if (!rows.ok()) return ReportFailure(s, rows.status());
  PrintBenchTable(s.out, *rows, options.repeat);
  if (auto json = a.Get("--json")) {
    if (const absl::Status st = WriteBenchJson(*json, options, *rows); !st.ok()) {
      return ReportFailure(s, st);
    }
    s.out << "wrote " << *json << '\n';
  }
  return kExitOk;
}

int CmdLoad(const std::vector<std::string>& args, const CliStreams& s) {
  ParsedArgs a;
  const FlagSpec spec = WithConnection({{"--clients", "--requests-per-client", "--deadline-ms",
                                         "--cancel-after-ms", "--json", "--option",
                                         "--quantization-bits"},
                                        {}});
  if (auto e = Parse("load", args, spec, &a)) return ReportUsage(s, *e);
  if (a.positionals.size() != 1) return ReportUsage(s, {"load needs exactly one INPUT mesh file"});
  LoadOptions options;
  options.input = a.positionals[0];
  const std::pair<const char*, int*> counts[] = {{"--clients", &options.clients},
                                                 {"--requests-per-client",
                                                  &options.requests_per_client}};
  for (const auto& [flag, target] : counts) {
    const auto v = a.Get(flag);
    if (!v) return ReportUsage(s, {absl::StrCat("load needs ", flag, " N")});
    // Each client is a thread: the cap keeps a typo from starting a million.
    if (!absl::SimpleAtoi(*v, target) || *target < 1 || *target > 10000) {
      return ReportUsage(s, {absl::StrCat(flag, " must be 1..10000, got '", *v, "'")});
    }
  }
  const std::pair<const char*, std::optional<std::chrono::milliseconds>*> times[] = {
      {"--deadline-ms", &options.deadline}, {"--cancel-after-ms", &options.cancel_after}};
  for (const auto& [flag, target] : times) {
    const auto v = a.Get(flag);
    if (!v) continue;
    int64_t ms = 0;
    if (!absl::SimpleAtoi(*v, &ms) || ms < 1 || ms > 86'400'000) {
      return ReportUsage(s, {absl::StrCat(flag, " must be 1..86400000 ms, got '", *v, "'")});
    }
    *target = std::chrono::milliseconds(ms);
  }
  if (auto code = ConnectFlags(a, s, &options.connection)) return *code;
  if (auto e = QuantizationFromArgs(a, &options.quantization_bits)) return ReportUsage(s, *e);
  if (auto e = OptionsFromArgs(a, &options.options)) return ReportUsage(s, *e);

  absl::StatusOr<LoadReport> report = RunLoad(options, &s.err);
  if (!report.ok()) return ReportFailure(s, report.status());
  PrintLoadReport(s.out, options, *report);
  if (auto json = a.Get("--json")) {
    if (const absl::Status st = WriteLoadJson(*json, options, *report); !st.ok()) {
      return ReportFailure(s, st);
    }
    s.out << "wrote " << *json << '\n';
  }
  return report->Passed() ? kExitOk : kExitFailure;
}

}  // namespace

std::string FormatError(const absl::Status& status) {
  return absl::StrCat("error: ", absl::StatusCodeToString(status.code()), ": ", status.message());
}

std::string UsageText() {
  return R"(blendseg: client of the blendseg segmentation service

usage:
  blendseg segment INPUT --out DIR [--server HOST:PORT] [--option NAME=VALUE ...]
                   [--timeout S] [--lb round_robin|pick_first] [--quantization-bits N]
                   [--face-initial-class] [--face-curvature] [--html]
      Segment one mesh (.ply .obj .off .stl .drc) and write DIR/result.json and
      DIR/segmentation.ply (input faces coloured by patch). Face i of the results
      is face i of INPUT. --quantization-bits: Draco position bits, default 20,
      0 = lossless. --option sets a SegmentOptions field by its dotted path,
      e.g. --option initial_labelling.sigma1=0.25 (see 'blendseg info').
  blendseg edit INPUT --out DIR [--server HOST:PORT]
                (--radius R | --scale S | --profile A:B | --sharpen | --add-blends R)
                [--patches ID,ID,...] [--sharp-angle DEG] [--option NAME=VALUE ...]
                [--edge-length-factor F] [--remesh-iterations N] [--quantization-bits N]
                [--html]
      Edit the rolling-ball blends of one mesh (paper 5.3) and write DIR/edited.ply,
      DIR/result.json (the edited mesh's segmentation, as segment writes it, plus
      an "edit" object), DIR/segmentation.ply and DIR/trajectories.ply.
      --radius R: new constant radius; --scale S: radii times S; --profile A:B:
      radius from A at the start to B at the end (or T0:R0,T1:R1,... samples,
      t in [0, 1] increasing); --sharpen: replace the blends by sharp edges;
      --add-blends R: new blends of radius R on edges sharper than --sharp-angle
      (default 30 degrees). --patches: blend patch ids as segment reports them
      for the same INPUT and options (default: every blend). --edge-length-factor,
      --remesh-iterations: the re-triangulated zone (server defaults 1 and 3,
      ranges [0.1, 10] and [0, 20]).
      --quantization-bits defaults to 0 here (lossless), so that the mesh outside
      the edit keeps its exact coordinates. Impossible edits (not a blend, no two
      supports, a radius the ball no longer fits) fail with nothing written.
  blendseg view DIR [--png OUT.png [--size WxH] [--page-options OPTS]]
      Write DIR/view.html from a segment or edit result folder: one self-contained
      page (no server, no network) showing the part by class or patch, the blend
      trajectories and, for an edit, before/after and the edit zone; hover or
      click a face for its patch. --png: also a snapshot through headless
      Chromium (chromium-headless-shell), default 1200x800; OPTS: the page's
      URL options, e.g. state=before&light=0. segment and edit take --html to
      write view.html directly.
  blendseg info [--server HOST:PORT] [--textproto]
      Server version, limits, stages and the default value of every option.
  blendseg health [--server HOST:PORT] [--service NAME]
      Exit 0 when the server reports SERVING, else print the state and exit 1.
  blendseg sample OUT [--size X,Y,Z] [--radius R] [--edge-length L]
      Write the sample part: a 100 x 60 x 40 box with r = 6 fillets (PLY with int
      face properties patch and class = the true segmentation).
  blendseg bench INPUT... [--server HOST:PORT] [--repeat N] [--json OUT]
                 [--option NAME=VALUE ...] [--quantization-bits N] [--edit OP]
      Segment each input N times (default 3) and print the median per-stage
      server time, client end-to-end time and faces/second. --edit OP: then
      edit every blend of each input N times (OP = scale:S, radius:R, sharpen
      or add-blends:R; the mesh sent lossless) and print the median time of
      each phase of the edit job (the edit stage alone is the time it adds on
      top of segmentation), the edit call's end-to-end time and faces/second.
  blendseg load INPUT --clients N --requests-per-client M [--server HOST:PORT]
                [--deadline-ms D] [--cancel-after-ms C] [--json OUT]
                [--option NAME=VALUE ...] [--quantization-bits N]
      Load test: after one reference run, N concurrent clients each send M
      Segment requests of INPUT. Prints the count per status, latency
      percentiles and throughput, and checks every accepted result against the
      reference and, afterwards, health and one more Segment. --deadline-ms:
      per-call deadline; --cancel-after-ms: cancel each call after C ms. Exit 1
      on a differing result, a status other than OK / RESOURCE_EXHAUSTED (and
      CANCELLED / DEADLINE_EXCEEDED in those modes) or a failed check.
  blendseg help | version

common flags of segment, edit, info, health, bench and load:
  --server HOST:PORT    gRPC target (default 127.0.0.1:50051); e.g.
                        dns:///blendseg:50051 with --lb round_robin to spread
                        calls over every address the name resolves to
  --timeout S           deadline of each call in seconds (default 600)
  --lb round_robin|pick_first   load-balancing policy (default pick_first)
  --retries N           segment, edit and bench: repeat a call that ends UNAVAILABLE
                        (server down, restarting, draining) up to N times,
                        waiting 0.25 s, 0.5 s, 1 s ... (max 4 s, +-20 %)
                        (default 3; load never retries)
  --tls                 use TLS, verifying the server against the system roots
  --tls-ca FILE         verify the server against this CA bundle (PEM)
  --tls-cert FILE --tls-key FILE   client certificate and key (mutual TLS)
  --tls-server-name NAME   expect this name in the server's certificate
                        (e.g. when --server is an IP address)
  --auth-token-file FILE   send 'authorization: Bearer <first line of FILE>';
                        without it the token comes from $BLENDSEG_AUTH_TOKEN
  Any --tls-* flag implies --tls.
exit status: 0 ok, 1 request or file error ("error: CODE: message"), 2 usage error.
)";
}

int RunCli(const std::vector<std::string>& args, const CliStreams& streams) {
  if (args.empty()) {
    streams.err << UsageText();
    return kExitUsage;
  }
  const std::string& command = args[0];
  const std::vector<std::string> rest(args.begin() + 1, args.end());
  for (const std::string& arg : rest) {
    if (arg == "--help" || arg == "-h") {
      streams.out << UsageText();
      return kExitOk;
    }
  }
  if (command == "help" || command == "--help" || command == "-h") {
    streams.out << UsageText();
    return kExitOk;
  }
  if (command == "version" || command == "--version") {
    streams.out << "blendseg " << BLENDSEG_VERSION << '\n';
    return kExitOk;
  }
  if (command == "segment") return CmdSegment(rest, streams);
  if (command == "edit") return CmdEdit(rest, streams);
  if (command == "info") return CmdInfo(rest, streams);
  if (command == "health") return CmdHealth(rest, streams);
  if (command == "sample") return CmdSample(rest, streams);
  if (command == "bench") return CmdBench(rest, streams);
  if (command == "load") return CmdLoad(rest, streams);
  if (command == "view") return CmdView(rest, streams);
  return ReportUsage(streams, {absl::StrCat("unknown command '", command,
                                            "'; commands are segment, edit, info, health, "
                                            "sample, bench, load, view, help")});
}

}  // namespace blendseg::client
