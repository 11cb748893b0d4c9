#include "bench_command.h"

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>

#include "absl/strings/str_cat.h"
#include "edit_command.h"
#include "json_writer.h"
#include "result_json.h"
#include "segment_command.h"

namespace blendseg::client {
namespace {

// PhaseOf names the part of an edit job that `stage` belongs to (see
// BenchEditRow::stages); `after_edit` once the edit stage has run.
std::string PhaseOf(v1::Stage stage, bool after_edit) {
  if (stage == v1::STAGE_DECODE) return "decode";
  if (stage == v1::STAGE_EDIT) return "edit";
  if (stage == v1::STAGE_ENCODE) return "encode";
  return after_edit ? "edited_segmentation" : "input_segmentation";
}

// DescribeOperation is the operation's API name, its value and what it
// applies to, e.g. "scale_radius 2 of every blend".
std::string DescribeOperation(const v1::EditRequest& request) {
  std::string text = OperationName(request);
  switch (request.operation_case()) {
    case v1::EditRequest::kSetRadius:
      absl::StrAppend(&text, " ", request.set_radius().radius());
      break;
    case v1::EditRequest::kScaleRadius:
      absl::StrAppend(&text, " ", request.scale_radius().scale());
      break;
    case v1::EditRequest::kAddBlends:
      // add_blends ignores patch ids: it blends the sharp edges.
      absl::StrAppend(&text, " ", request.add_blends().radius(), " on every sharp edge");
      return text;
    case v1::EditRequest::kRadiusProfile:
    case v1::EditRequest::kSharpen:
    case v1::EditRequest::OPERATION_NOT_SET:
      break;
  }
  absl::StrAppend(&text, " of every blend");
  return text;
}

// RunEdits sends `request` (mesh and options set) options.repeat times and
// collects the medians; `faces` is the input's face count.
absl::StatusOr<BenchEditRow> RunEdits(Client& client, const BenchOptions& options,
                                      const std::string& path, const v1::EditRequest& request,
                                      uint64_t faces, std::ostream* log) {
  BenchEditRow row;
  row.operation = DescribeOperation(request);
  // Stages keyed by phase and stage, phases by name, in first-seen order;
  // one value per run (a stage that repeats within a phase is summed).
  std::vector<std::pair<std::string, std::string>> stage_order;
  std::map<std::pair<std::string, std::string>, std::vector<double>> stage_ms;
  std::vector<std::string> phase_order;
  std::map<std::string, std::vector<double>> phase_ms;
  std::map<std::string, std::vector<double>> step_ms;
  for (int run = 0; run < options.repeat; ++run) {
    const auto start = std::chrono::steady_clock::now();
    absl::StatusOr<EditReply> reply = client.Edit(request);
    const double ms = MillisecondsSince(start);
    if (!reply.ok()) {
      return absl::Status(reply.status().code(),
                          absl::StrCat(path, " (edit run ", run + 1, "/", options.repeat,
                                       "): ", reply.status().message()));
    }
    row.client_ms.push_back(ms);
    const v1::EditSummary& summary = reply->summary;
    row.blends = summary.blends_size();
    row.zone_faces_in = summary.statistics().zone_faces_in();
    row.zone_faces_out = summary.statistics().zone_faces_out();
    row.edited_faces = summary.face_count();

    std::map<std::pair<std::string, std::string>, double> run_stage_ms;
    std::map<std::string, double> run_phase_ms;
    bool after_edit = false;
    for (const v1::StageTiming& t : summary.timings()) {
      if (t.stage() == v1::STAGE_EDIT) after_edit = true;
      const std::string phase = PhaseOf(t.stage(), after_edit);
      const std::pair<std::string, std::string> key(phase, StageKey(t.stage()));
      if (std::find(stage_order.begin(), stage_order.end(), key) == stage_order.end()) {
        stage_order.push_back(key);
      }
      if (std::find(phase_order.begin(), phase_order.end(), phase) == phase_order.end()) {
        phase_order.push_back(phase);
      }
      run_stage_ms[key] += t.ms();
      run_phase_ms[phase] += t.ms();
    }
    const v1::EditStatistics& st = summary.statistics();
    const std::pair<std::string, double> steps[] = {{"trajectories", st.trajectories_ms()},
                                                    {"zone", st.zone_ms()},
                                                    {"move", st.move_ms()},
                                                    {"remesh", st.remesh_ms()},
                                                    {"check", st.check_ms()}};
    for (const auto& [name, step] : steps) step_ms[name].push_back(step);
    for (const auto& [key, total] : run_stage_ms) stage_ms[key].push_back(total);
    for (const auto& [phase, total] : run_phase_ms) phase_ms[phase].push_back(total);
    if (log != nullptr) {
      char buf[64];
      std::snprintf(buf, sizeof(buf), "%.1f ms", ms);
      *log << "bench " << path << " edit run " << run + 1 << "/" << options.repeat << ": "
           << buf << '\n';
      log->flush();
    }
  }
  for (const char* name : {"trajectories", "zone", "move", "remesh", "check"}) {
    row.edit_step_median_ms.push_back({name, Median(step_ms[name])});
  }
  for (const auto& key : stage_order) {
    row.stages.push_back({key.first, key.second, Median(stage_ms[key])});
  }
  for (const std::string& phase : phase_order) {
    row.phase_median_ms.emplace_back(phase, Median(phase_ms[phase]));
  }
  // A run without an edit timing counts as 0 for the edit stage.
  std::vector<double> edit_ms = phase_ms["edit"];
  edit_ms.resize(static_cast<size_t>(options.repeat), 0.0);
  row.edit_stage_median_ms = Median(edit_ms);
  row.client_median_ms = Median(row.client_ms);
  row.faces_per_second = row.client_median_ms > 0 ? faces / (row.client_median_ms / 1000.0) : 0;
  row.edit_stage_faces_per_second =
      row.edit_stage_median_ms > 0 ? faces / (row.edit_stage_median_ms / 1000.0) : 0;
  return row;
}

// WriteEditRow writes an input's "edit" member.
void WriteEditRow(JsonWriter& w, const BenchEditRow& e) {
  w.Key("edit");
  w.BeginObject();
  w.Key("blends");
  w.Uint(e.blends);
  w.Key("zone_faces_in");
  w.Uint(e.zone_faces_in);
  w.Key("zone_faces_out");
  w.Uint(e.zone_faces_out);
  w.Key("edited_faces");
  w.Uint(e.edited_faces);
  w.Key("encode_ms");
  w.Double(e.encode_ms);
  // An array, not an object: the stages of the two segmentations repeat.
  w.Key("stages_ms");
  w.BeginArray();
  for (const BenchEditRow::StageTime& t : e.stages) {
    w.BeginObject();
    w.Key("phase");
    w.String(t.phase);
    w.Key("stage");
    w.String(t.stage);
    w.Key("ms");
    w.Double(t.median_ms);
    w.EndObject();
  }
  w.EndArray();
  w.Key("phases_ms");
  w.BeginObject();
  for (const auto& [phase, ms] : e.phase_median_ms) {
    w.Key(phase);
    w.Double(ms);
  }
  w.EndObject();
  w.Key("edit_stage_ms");
  w.Double(e.edit_stage_median_ms);
  w.Key("edit_steps_ms");
  w.BeginObject();
  for (const auto& [step, ms] : e.edit_step_median_ms) {
    w.Key(step);
    w.Double(ms);
  }
  w.EndObject();
  w.Key("client_ms");
  w.BeginArray();
  for (const double ms : e.client_ms) w.Double(ms);
  w.EndArray();
  w.Key("client_median_ms");
  w.Double(e.client_median_ms);
  w.Key("faces_per_second");
  w.Double(e.faces_per_second);
  w.Key("edit_stage_faces_per_second");
  w.Double(e.edit_stage_faces_per_second);
  w.EndObject();
}

}  // namespace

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
  if (options.edit && options.edit->operation_case() == v1::EditRequest::OPERATION_NOT_SET) {
    return absl::InvalidArgumentError("the bench's edit request has no operation");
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

    // The edit's lossless encoding, made before the segment request takes
    // the Draco bytes (the same bytes when the bench is lossless too).
    v1::EditRequest edit_request;
    double edit_encode_ms = 0;
    if (options.edit) {
      edit_request = *options.edit;
      edit_request.clear_patch_ids();  // every blend
      *edit_request.mutable_options() = options.options;
      if (options.quantization_bits == 0) {
        edit_request.mutable_mesh()->set_draco(input->draco);
        edit_encode_ms = input->encode_ms;
      } else {
        absl::StatusOr<EncodedInput> lossless = ReadAndEncode(path, /*quantization_bits=*/0);
        if (!lossless.ok()) return lossless.status();
        edit_request.mutable_mesh()->set_draco(std::move(lossless->draco));
        edit_encode_ms = lossless->encode_ms;
      }
    }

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
    if (options.edit) {
      absl::StatusOr<BenchEditRow> edit =
          RunEdits(**client, options, path, edit_request, row.faces, log);
      if (!edit.ok()) return edit.status();
      row.edit = *std::move(edit);
      row.edit->encode_ms = edit_encode_ms;
    }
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
  auto number = [](double v, int decimals) {
    char b[64];
    std::snprintf(b, sizeof(b), "%.*f", decimals, v);
    return std::string(b);
  };
  // line writes one table row: `label`, then cell(row) for every input.
  auto line = [&](const std::string& label,
                  const std::function<std::string(const BenchRow&)>& cell) {
    char buf[256];
    std::snprintf(buf, sizeof(buf), "%-26s", label.c_str());
    out << buf;
    for (const BenchRow& r : rows) {
      std::snprintf(buf, sizeof(buf), " %*s", static_cast<int>(width), cell(r).c_str());
      out << buf;
    }
    out << '\n';
  };
  auto header = [&] {
    char buf[256];
    std::snprintf(buf, sizeof(buf), "%-26s", "");
    out << buf;
    for (const std::string& n : names) {
      std::snprintf(buf, sizeof(buf), " %*s", static_cast<int>(width), n.c_str());
      out << buf;
    }
    out << '\n';
  };
  const std::string runs =
      absl::StrCat("median of ", repeat, " run", repeat == 1 ? "" : "s", " per input, ms\n");

  out << runs;
  header();
  line("faces", [](const BenchRow& r) { return absl::StrCat(r.faces); });
  line("patches", [](const BenchRow& r) { return absl::StrCat(r.patches); });
  line("client encode", [&](const BenchRow& r) { return number(r.encode_ms, 1); });
  for (const std::string& stage : stages) {
    line("  " + stage, [&](const BenchRow& r) {
      std::string text = "-";
      for (const auto& [key, ms] : r.stage_median_ms) {
        if (key == stage) text = number(ms, 1);
      }
      return text;
    });
  }
  line("server sum", [&](const BenchRow& r) {
    double sum = 0;
    for (const auto& [key, ms] : r.stage_median_ms) sum += ms;
    return number(sum, 1);
  });
  line("client end-to-end", [&](const BenchRow& r) { return number(r.client_median_ms, 1); });
  line("faces/s (end-to-end)", [&](const BenchRow& r) { return number(r.faces_per_second, 0); });

  const auto edited = std::find_if(rows.begin(), rows.end(),
                                   [](const BenchRow& r) { return r.edit.has_value(); });
  if (edited == rows.end()) return;
  std::vector<std::string> phases;  // union, in first-seen order
  for (const BenchRow& r : rows) {
    if (!r.edit) continue;
    for (const auto& [phase, ms] : r.edit->phase_median_ms) {
      if (std::find(phases.begin(), phases.end(), phase) == phases.end()) phases.push_back(phase);
    }
  }
  // edit_cell is `cell` of the row's edit measurements, "-" without them.
  auto edit_cell = [](const std::function<std::string(const BenchEditRow&)>& cell) {
    return [cell](const BenchRow& r) { return r.edit ? cell(*r.edit) : std::string("-"); };
  };
  out << "\nedit " << edited->edit->operation << ", " << runs;
  header();
  line("edited blends", edit_cell([](const BenchEditRow& e) { return absl::StrCat(e.blends); }));
  line("zone faces in -> out", edit_cell([](const BenchEditRow& e) {
         return absl::StrCat(e.zone_faces_in, " -> ", e.zone_faces_out);
       }));
  line("client encode (lossless)",
       edit_cell([&](const BenchEditRow& e) { return number(e.encode_ms, 1); }));
  for (const std::string& phase : phases) {
    std::string label = "  " + phase;
    std::replace(label.begin(), label.end(), '_', ' ');
    line(label, edit_cell([&](const BenchEditRow& e) {
           std::string text = "-";
           for (const auto& [key, ms] : e.phase_median_ms) {
             if (key == phase) text = number(ms, 1);
           }
           return text;
         }));
    if (phase != "edit") continue;
    for (const char* step : {"trajectories", "zone", "move", "remesh", "check"}) {
      line(absl::StrCat("    ", step), edit_cell([&](const BenchEditRow& e) {
             std::string text = "-";
             for (const auto& [key, ms] : e.edit_step_median_ms) {
               if (key == step) text = number(ms, 1);
             }
             return text;
           }));
    }
  }
  line("server sum", edit_cell([&](const BenchEditRow& e) {
         double sum = 0;
         for (const auto& [phase, ms] : e.phase_median_ms) sum += ms;
         return number(sum, 1);
       }));
  line("client end-to-end",
       edit_cell([&](const BenchEditRow& e) { return number(e.client_median_ms, 1); }));
  line("faces/s (end-to-end)",
       edit_cell([&](const BenchEditRow& e) { return number(e.faces_per_second, 0); }));
  line("faces/s (edit stage)", edit_cell([&](const BenchEditRow& e) {
         return number(e.edit_stage_faces_per_second, 0);
       }));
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
  if (options.edit) {
    w.Key("edit");
    WriteEditOperation(w, *options.edit);
  }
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
    if (r.edit) WriteEditRow(w, *r.edit);
    w.EndObject();
  }
  w.EndArray();
  w.EndObject();
  if (!w.Finish()) return absl::InternalError(absl::StrCat("writing ", path, " failed"));
  return absl::OkStatus();
}

}  // namespace blendseg::client
