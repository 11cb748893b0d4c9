#include "bench_command.h"

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>

#include "absl/strings/str_cat.h"
#include "json_writer.h"
#include "result_json.h"
#include "segment_command.h"

namespace blendseg::client {

double Median(std::vector<double> values) {
  if (values.empty()) return 0;
  std::sort(values.begin(), values.end());
  const size_t n = values.size();
  return n % 2 == 1 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
}

absl::StatusOr<std::vector<BenchRow>> RunBench(const BenchOptions& options, std::ostream* log) {
  if (options.inputs.empty()) return absl::InvalidArgumentError("bench needs at least one input");
  if (options.repeat < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("--repeat must be at least 1, got ", options.repeat));
  }
  absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options.connection);
  if (!client.ok()) return client.status();

  std::vector<BenchRow> rows;
  for (const std::string& path : options.inputs) {
    absl::StatusOr<EncodedInput> input = ReadAndEncode(path, options.quantization_bits);
    if (!input.ok()) return input.status();

    BenchRow row;
    row.input = path;
    row.faces = input->mesh.num_faces();
    row.vertices = input->mesh.num_vertices();
    row.draco_bytes = input->draco.size();
    row.encode_ms = input->encode_ms;

    v1::SegmentRequest request;
    request.mutable_mesh()->set_draco(std::move(input->draco));
    *request.mutable_options() = options.options;

    std::vector<std::string> stage_order;
    std::map<std::string, std::vector<double>> stage_ms;
    for (int run = 0; run < options.repeat; ++run) {
      const auto start = std::chrono::steady_clock::now();
      absl::StatusOr<SegmentReply> reply = (*client)->Segment(request);
      const double ms = MillisecondsSince(start);
      if (!reply.ok()) {
        return absl::Status(reply.status().code(),
                            absl::StrCat(path, " (run ", run + 1, "/", options.repeat,
                                         "): ", reply.status().message()));
      }
      row.client_ms.push_back(ms);
      row.patches = reply->patches.size();
      for (const v1::StageTiming& t : reply->summary.timings()) {
        const std::string key = StageKey(t.stage());
        if (stage_ms.find(key) == stage_ms.end()) stage_order.push_back(key);
        stage_ms[key].push_back(t.ms());
      }
      if (log != nullptr) {
        char buf[64];
        std::snprintf(buf, sizeof(buf), "%.1f ms", ms);
        *log << "bench " << path << " run " << run + 1 << "/" << options.repeat << ": " << buf
             << '\n';
        log->flush();
      }
    }
    for (const std::string& key : stage_order) {
      row.stage_median_ms.emplace_back(key, Median(stage_ms[key]));
    }
    row.client_median_ms = Median(row.client_ms);
    row.faces_per_second =
        row.client_median_ms > 0 ? row.faces / (row.client_median_ms / 1000.0) : 0;
    rows.push_back(std::move(row));
  }
  return rows;
}

void PrintBenchTable(std::ostream& out, const std::vector<BenchRow>& rows, int repeat) {
  // Columns: the metric, then one per input (named by file name).
  std::vector<std::string> names;
  size_t width = 12;
  for (const BenchRow& r : rows) {
    names.push_back(std::filesystem::path(r.input).filename().string());
    width = std::max(width, names.back().size());
  }
  std::vector<std::string> stages;  // union, in first-seen order
  for (const BenchRow& r : rows) {
    for (const auto& [key, ms] : r.stage_median_ms) {
      if (std::find(stages.begin(), stages.end(), key) == stages.end()) stages.push_back(key);
    }
  }
  char buf[256];
  auto cell = [&](const std::string& text) {
    std::snprintf(buf, sizeof(buf), " %*s", static_cast<int>(width), text.c_str());
    out << buf;
  };
  auto number = [](double v, int decimals) {
    char b[64];
    std::snprintf(b, sizeof(b), "%.*f", decimals, v);
    return std::string(b);
  };
  auto label = [&](const std::string& text) {
    std::snprintf(buf, sizeof(buf), "%-26s", text.c_str());
    out << buf;
  };

  out << "median of " << repeat << " run" << (repeat == 1 ? "" : "s") << " per input, ms\n";
  label("");
  for (const std::string& n : names) cell(n);
  out << '\n';
  label("faces");
  for (const BenchRow& r : rows) cell(absl::StrCat(r.faces));
  out << '\n';
  label("patches");
  for (const BenchRow& r : rows) cell(absl::StrCat(r.patches));
  out << '\n';
  label("client encode");
  for (const BenchRow& r : rows) cell(number(r.encode_ms, 1));
  out << '\n';
  for (const std::string& stage : stages) {
    label("  " + stage);
    for (const BenchRow& r : rows) {
      std::string text = "-";
      for (const auto& [key, ms] : r.stage_median_ms) {
        if (key == stage) text = number(ms, 1);
      }
      cell(text);
    }
    out << '\n';
  }
  label("server sum");
  for (const BenchRow& r : rows) {
    double sum = 0;
    for (const auto& [key, ms] : r.stage_median_ms) sum += ms;
    cell(number(sum, 1));
  }
  out << '\n';
  label("client end-to-end");
  for (const BenchRow& r : rows) cell(number(r.client_median_ms, 1));
  out << '\n';
  label("faces/s (end-to-end)");
  for (const BenchRow& r : rows) cell(number(r.faces_per_second, 0));
  out << '\n';
}

absl::Status WriteBenchJson(const std::string& path, const BenchOptions& options,
                            const std::vector<BenchRow>& rows) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) {
    return absl::InternalError(absl::StrCat("cannot create ", path, ": ", std::strerror(errno)));
  }
  JsonWriter w(out);
  w.BeginObject(/*multiline=*/true);
  w.Key("server");
  w.String(options.connection.target);
  w.Key("repeat");
  w.Int(options.repeat);
  w.Key("quantization_bits");
  w.Int(options.quantization_bits);
  w.Key("inputs");
  w.BeginArray(/*multiline=*/true);
  for (const BenchRow& r : rows) {
    w.BeginObject();
    w.Key("input");
    w.String(r.input);
    w.Key("faces");
    w.Uint(r.faces);
    w.Key("vertices");
    w.Uint(r.vertices);
    w.Key("draco_bytes");
    w.Uint(r.draco_bytes);
    w.Key("patches");
    w.Uint(r.patches);
    w.Key("encode_ms");
    w.Double(r.encode_ms);
    w.Key("stages_ms");
    w.BeginObject();
    for (const auto& [key, ms] : r.stage_median_ms) {
      w.Key(key);
      w.Double(ms);
    }
    w.EndObject();
    w.Key("client_ms");
    w.BeginArray();
    for (const double ms : r.client_ms) w.Double(ms);
    w.EndArray();
    w.Key("client_median_ms");
    w.Double(r.client_median_ms);
    w.Key("faces_per_second");
    w.Double(r.faces_per_second);
    w.EndObject();
  }
  w.EndArray();
  w.EndObject();
  if (!w.Finish()) return absl::InternalError(absl::StrCat("writing ", path, " failed"));
  return absl::OkStatus();
}

}  // namespace blendseg::client
