#include "load_command.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <queue>
#include <system_error>
#include <thread>
#include <utility>

#include <grpcpp/grpcpp.h>

#include "absl/strings/str_cat.h"
#include "json_writer.h"
#include "result_json.h"
#include "segment_command.h"

namespace blendseg::client {
namespace {

using Clock = std::chrono::steady_clock;

// CancelTimer cancels registered calls when their time comes, from one
// thread of its own, so that every caller can block in its synchronous call.
class CancelTimer {
 public:
  CancelTimer() : thread_([this] { Loop(); }) {}
  ~CancelTimer() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }
  CancelTimer(const CancelTimer&) = delete;
  CancelTimer& operator=(const CancelTimer&) = delete;

  // Add arranges for context->TryCancel() at `when`; returns the id for
  // Remove.
  uint64_t Add(grpc::ClientContext* context, Clock::time_point when) {
    std::lock_guard<std::mutex> lock(mu_);
    const uint64_t id = next_id_++;
    contexts_.emplace(id, context);
    const bool earliest = due_.empty() || when < due_.top().first;
    due_.emplace(when, id);
    if (earliest) cv_.notify_all();
    return id;
  }

  // Remove must come before the context is destroyed: afterwards the timer
  // does not touch it. Removing an id that already fired is fine.
  void Remove(uint64_t id) {
    std::lock_guard<std::mutex> lock(mu_);
    contexts_.erase(id);
  }

 private:
  void Loop() {
    std::unique_lock<std::mutex> lock(mu_);
    while (!stop_) {
      if (due_.empty()) {
        cv_.wait(lock);  // Add or the destructor notifies
        continue;
      }
      const auto [when, id] = due_.top();
      if (Clock::now() < when) {
        cv_.wait_until(lock, when);
        continue;
      }
      due_.pop();
      // Under the lock, so Remove (and the context's destruction) waits.
      // TryCancel does not block.
      if (auto it = contexts_.find(id); it != contexts_.end()) {
        it->second->TryCancel();
        contexts_.erase(it);
      }
    }
  }

  using Due = std::pair<Clock::time_point, uint64_t>;
  std::mutex mu_;
  std::condition_variable cv_;
  std::priority_queue<Due, std::vector<Due>, std::greater<Due>> due_;
  std::map<uint64_t, grpc::ClientContext*> contexts_;
  uint64_t next_id_ = 0;
  bool stop_ = false;
  std::thread thread_;  // last: starts once the members above exist
};

// CallRecord is the outcome of one load call.
struct CallRecord {
  absl::StatusCode code = absl::StatusCode::kUnknown;
  std::string message;     // non-OK calls
  double ms = 0;           // client time
  std::string difference;  // OK calls: DescribeDifference with the reference
};

bool IsExpected(absl::StatusCode code, const LoadOptions& options) {
  switch (code) {
    case absl::StatusCode::kOk:
    case absl::StatusCode::kResourceExhausted:
      return true;
    case absl::StatusCode::kCancelled:
      return options.cancel_after.has_value();
    case absl::StatusCode::kDeadlineExceeded:
      return options.deadline.has_value();
    default:
      return false;
  }
}

std::string StatusText(const absl::Status& status) {
  if (status.ok()) return "OK";
  return absl::StrCat(absl::StatusCodeToString(status.code()), ": ", status.message());
}

std::string Fixed(double value, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*f", decimals, value);
  return buf;
}

}  // namespace

LatencyStats LatencyStatsOf(std::vector<double> ms) {
  LatencyStats stats;
  stats.count = ms.size();
  if (ms.empty()) return stats;
  std::sort(ms.begin(), ms.end());
  // Nearest rank: the smallest value with at least p% of the values at or
  // below it.
  auto rank = [&ms](double p) {
    const size_t r = static_cast<size_t>(std::ceil(p / 100.0 * static_cast<double>(ms.size())));
    return ms[std::clamp<size_t>(r, 1, ms.size()) - 1];
  };
  stats.p50_ms = rank(50);
  stats.p90_ms = rank(90);
  stats.p99_ms = rank(99);
  stats.max_ms = ms.back();
  return stats;
}

std::string DescribeDifference(const SegmentReply& reference, const SegmentReply& reply) {
  const std::vector<uint32_t>& want = reference.face_patch;
  const std::vector<uint32_t>& got = reply.face_patch;
  if (got.size() != want.size()) {
    return absl::StrCat("face_patch has ", got.size(), " entries, the reference's ", want.size());
  }
  const auto [w, g] = std::mismatch(want.begin(), want.end(), got.begin());
  if (w != want.end()) {
    return absl::StrCat("face ", w - want.begin(), " is in patch ", *g, ", in the reference in ",
                        *w);
  }
  if (reply.patches.size() != reference.patches.size()) {
    return absl::StrCat(reply.patches.size(), " patches, the reference has ",
                        reference.patches.size());
  }
  for (size_t i = 0; i < reply.patches.size(); ++i) {
    const v1::Patch& a = reference.patches[i];
    const v1::Patch& b = reply.patches[i];
    if (a.id() != b.id() || a.patch_class() != b.patch_class()) {
      return absl::StrCat("patch entry ", i, " is ", b.id(), " (", PatchClassKey(b.patch_class()),
                          "), in the reference ", a.id(), " (", PatchClassKey(a.patch_class()),
                          ")");
    }
  }
  return "";
}

absl::StatusOr<LoadReport> RunLoad(const LoadOptions& options, std::ostream* log) {
  if (options.clients < 1) {
    return absl::InvalidArgumentError(absl::StrCat("clients must be >= 1, got ", options.clients));
  }
  if (options.requests_per_client < 1) {
    return absl::InvalidArgumentError(absl::StrCat("requests_per_client must be >= 1, got ",
                                                   options.requests_per_client));
  }
  if ((options.deadline && options.deadline->count() <= 0) ||
      (options.cancel_after && options.cancel_after->count() <= 0)) {
    return absl::InvalidArgumentError("deadline and cancel_after must be > 0 ms");
  }
  absl::StatusOr<EncodedInput> input = ReadAndEncode(options.input, options.quantization_bits);
  if (!input.ok()) return input.status();
  // One Client for every caller: the server admits calls, not connections,
  // and gRPC channels with the same target and arguments share one
  // connection (the global subchannel pool) anyway, so a Client per thread
  // would look the same to the server. The generated gRPC stub is thread-safe; every call
  // has its own ClientContext (deadline, cancellation).
  absl::StatusOr<std::unique_ptr<Client>> connected = Client::Connect(options.connection);
  if (!connected.ok()) return connected.status();
  Client& client = **connected;

  LoadReport report;
  report.input = options.input;
  report.faces = input->mesh.num_faces();
  v1::SegmentRequest request;
  request.mutable_mesh()->set_draco(std::move(input->draco));
  *request.mutable_options() = options.options;

  absl::StatusOr<SegmentReply> reference = client.Segment(request);
  if (!reference.ok()) {
    return absl::Status(reference.status().code(),
                        absl::StrCat("reference run: ", reference.status().message()));
  }
  report.reference_ms = reference->wall_ms;
  report.reference_patches = reference->patches.size();
  if (log != nullptr) {
    *log << "load: reference run " << Fixed(report.reference_ms, 1) << " ms, " << report.faces
         << " faces, " << report.reference_patches << " patches\n";
    *log << "load: starting " << options.clients << " clients x " << options.requests_per_client
         << (options.requests_per_client == 1 ? " request\n" : " requests\n");
    log->flush();
  }

  const int64_t per_client = options.requests_per_client;
  report.total_calls = static_cast<int64_t>(options.clients) * per_client;
  std::vector<CallRecord> records(static_cast<size_t>(report.total_calls));
  std::optional<CancelTimer> timer;
  if (options.cancel_after) timer.emplace();

  // Every caller waits for `go`, so that the calls arrive as one burst
  // rather than trickling in while threads are created.
  std::mutex start_mu;
  std::condition_variable start_cv;
  bool go = false;
  bool abandon = false;
  auto caller = [&](int64_t first_record) {
    {
      std::unique_lock<std::mutex> lock(start_mu);
      start_cv.wait(lock, [&] { return go; });  // set right after the threads exist
      if (abandon) return;
    }
    for (int64_t r = 0; r < per_client; ++r) {
      CallRecord& record = records[static_cast<size_t>(first_record + r)];
      grpc::ClientContext context;
      if (options.deadline) {
        context.set_deadline(std::chrono::system_clock::now() + *options.deadline);
      }
      const Clock::time_point start = Clock::now();
      std::optional<uint64_t> timer_id;
      if (timer) timer_id = timer->Add(&context, start + *options.cancel_after);
      absl::StatusOr<SegmentReply> reply = client.SegmentWithContext(&context, request);
      record.ms = MillisecondsSince(start);
      if (timer_id) timer->Remove(*timer_id);
      record.code = reply.status().code();
      if (reply.ok()) {
        record.difference = DescribeDifference(*reference, *reply);
      } else {
        record.message = std::string(reply.status().message());
      }
    }
  };

  std::vector<std::thread> threads;
  threads.reserve(static_cast<size_t>(options.clients));
  try {
    for (int c = 0; c < options.clients; ++c) threads.emplace_back(caller, c * per_client);
  } catch (const std::system_error& e) {
    {
      std::lock_guard<std::mutex> lock(start_mu);
      go = abandon = true;
    }
    start_cv.notify_all();
    for (std::thread& t : threads) t.join();
    return absl::ResourceExhaustedError(absl::StrCat("cannot start ", options.clients,
                                                     " client threads (", threads.size(),
                                                     " started): ", e.what()));
  }
  const Clock::time_point load_start = Clock::now();
  {
    std::lock_guard<std::mutex> lock(start_mu);
    go = true;
  }
  start_cv.notify_all();
  for (std::thread& t : threads) t.join();
  report.wall_ms = MillisecondsSince(load_start);
  timer.reset();

  std::vector<double> accepted_ms, refused_ms;
  for (const CallRecord& record : records) {
    ++report.by_code[record.code];
    if (!IsExpected(record.code, options)) ++report.unexpected;
    if (record.code == absl::StatusCode::kOk) {
      ++report.accepted;
      accepted_ms.push_back(record.ms);
      if (!record.difference.empty() && report.mismatches++ == 0) {
        report.first_mismatch = record.difference;
      }
    } else {
      report.first_message.emplace(record.code, record.message);
      if (record.code == absl::StatusCode::kResourceExhausted) {
        ++report.exhausted;
        refused_ms.push_back(record.ms);
      }
    }
  }
  report.accepted_latency = LatencyStatsOf(std::move(accepted_ms));
  report.refused_latency = LatencyStatsOf(std::move(refused_ms));
  const double seconds = report.wall_ms / 1000.0;
  if (seconds > 0) {
    report.accepted_per_second = static_cast<double>(report.accepted) / seconds;
    report.calls_per_second = static_cast<double>(report.total_calls) / seconds;
  }
  if (log != nullptr) {
    *log << "load: " << report.total_calls << " calls done in " << Fixed(report.wall_ms, 1)
         << " ms; checking the server\n";
    log->flush();
  }

  report.health_after = client.CheckHealth();
  // Cancelled jobs may hold queue slots until a worker notices; the server
  // has no notification of a freed slot, so back off and retry, bounded.
  const Clock::time_point give_up = Clock::now() + options.recovery_limit;
  std::chrono::milliseconds backoff{50};
  absl::StatusOr<SegmentReply> after = absl::UnknownError("not run");
  for (;;) {
    ++report.segment_after_attempts;
    after = client.Segment(request);
    if (after.ok() || after.status().code() != absl::StatusCode::kResourceExhausted ||
        Clock::now() + backoff > give_up) {
      break;
    }
    std::this_thread::sleep_for(backoff);
    backoff = std::min(2 * backoff, std::chrono::milliseconds(1000));
  }
  if (!after.ok()) {
    report.segment_after = after.status();
  } else if (std::string why = DescribeDifference(*reference, *after); !why.empty()) {
    report.segment_after = absl::InternalError(absl::StrCat("differs from the reference: ", why));
  }
  return report;
}

void PrintLoadReport(std::ostream& out, const LoadOptions& options, const LoadReport& report) {
  char buf[512];
  auto row = [&](const std::string& label, const std::string& value) {
    std::snprintf(buf, sizeof(buf), "%-22s %s\n", label.c_str(), value.c_str());
    out << buf;
  };
  auto latency = [](const LatencyStats& s) {
    if (s.count == 0) return std::string("-");
    return absl::StrCat("p50 ", Fixed(s.p50_ms, 1), "  p90 ", Fixed(s.p90_ms, 1), "  p99 ",
                        Fixed(s.p99_ms, 1), "  max ", Fixed(s.max_ms, 1), "  (", s.count,
                        " calls)");
  };
  auto millis = [](const std::optional<std::chrono::milliseconds>& v) {
    return v ? absl::StrCat(v->count(), " ms") : std::string("none");
  };

  row("input", absl::StrCat(std::filesystem::path(report.input).filename().string(), " (",
                            report.faces, " faces)"));
  row("load", absl::StrCat(options.clients, " clients x ", options.requests_per_client,
                           options.requests_per_client == 1 ? " request" : " requests", " = ",
                           report.total_calls, " calls; deadline ",
                           millis(options.deadline), ", cancel after ",
                           millis(options.cancel_after)));
  row("reference run", absl::StrCat(Fixed(report.reference_ms, 1), " ms, ",
                                    report.reference_patches, " patches"));
  for (const auto& [code, count] : report.by_code) {
    std::string value = absl::StrCat(count);
    if (const auto it = report.first_message.find(code); it != report.first_message.end()) {
      absl::StrAppend(&value, "  (first: ", it->second, ")");
    }
    if (!IsExpected(code, options)) absl::StrAppend(&value, "  UNEXPECTED");
    row("  " + absl::StatusCodeToString(code), value);
  }
  row("accepted latency ms", latency(report.accepted_latency));
  row("refused latency ms", latency(report.refused_latency));
  row("wall", absl::StrCat(Fixed(report.wall_ms, 1), " ms"));
  row("throughput",
      absl::StrCat(Fixed(report.accepted_per_second, 2), " accepted/s (",
                   Fixed(report.accepted_per_second * static_cast<double>(report.faces), 0),
                   " faces/s), ", Fixed(report.calls_per_second, 2), " calls/s"));
  row("result mismatches",
      report.mismatches == 0
          ? std::string("0")
          : absl::StrCat(report.mismatches, " of ", report.accepted, " (first: ",
                         report.first_mismatch, ")"));
  row("health after", StatusText(report.health_after));
  row("segment after", absl::StrCat(StatusText(report.segment_after), " (",
                                    report.segment_after_attempts, " attempt",
                                    report.segment_after_attempts == 1 ? "" : "s", ")"));
  out << (report.Passed() ? "PASS" : "FAIL") << '\n';
}

absl::Status WriteLoadJson(const std::string& path, const LoadOptions& options,
                           const LoadReport& report) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) {
    return absl::InternalError(absl::StrCat("cannot create ", path, ": ", std::strerror(errno)));
  }
  JsonWriter w(out);
  auto optional_ms = [&w](const std::optional<std::chrono::milliseconds>& v) {
    if (v) {
      w.Int(v->count());
    } else {
      w.Null();
    }
  };
  auto latency = [&w](const LatencyStats& s) {
    w.BeginObject();
    w.Key("count");
    w.Uint(s.count);
    w.Key("p50");
    w.Double(s.p50_ms);
    w.Key("p90");
    w.Double(s.p90_ms);
    w.Key("p99");
    w.Double(s.p99_ms);
    w.Key("max");
    w.Double(s.max_ms);
    w.EndObject();
  };
  w.BeginObject(/*multiline=*/true);
  w.Key("server");
  w.String(options.connection.target);
  w.Key("input");
  w.String(report.input);
  w.Key("faces");
  w.Uint(report.faces);
  w.Key("clients");
  w.Int(options.clients);
  w.Key("requests_per_client");
  w.Int(options.requests_per_client);
  w.Key("deadline_ms");
  optional_ms(options.deadline);
  w.Key("cancel_after_ms");
  optional_ms(options.cancel_after);
  w.Key("reference_ms");
  w.Double(report.reference_ms);
  w.Key("total_calls");
  w.Int(report.total_calls);
  w.Key("status_counts");
  w.BeginObject();
  for (const auto& [code, count] : report.by_code) {
    w.Key(absl::StatusCodeToString(code));
    w.Int(count);
  }
  w.EndObject();
  w.Key("accepted");
  w.Int(report.accepted);
  w.Key("resource_exhausted");
  w.Int(report.exhausted);
  w.Key("unexpected");
  w.Int(report.unexpected);
  w.Key("mismatches");
  w.Int(report.mismatches);
  w.Key("accepted_latency_ms");
  latency(report.accepted_latency);
  w.Key("refused_latency_ms");
  latency(report.refused_latency);
  w.Key("wall_ms");
  w.Double(report.wall_ms);
  w.Key("accepted_per_second");
  w.Double(report.accepted_per_second);
  w.Key("calls_per_second");
  w.Double(report.calls_per_second);
  w.Key("health_after");
  w.String(StatusText(report.health_after));
  w.Key("segment_after");
  w.String(StatusText(report.segment_after));
  w.Key("segment_after_attempts");
  w.Int(report.segment_after_attempts);
  w.Key("passed");
  w.Bool(report.Passed());
  w.EndObject();
  if (!w.Finish()) return absl::InternalError(absl::StrCat("writing ", path, " failed"));
  return absl::OkStatus();
}

}  // namespace blendseg::client
