#include "server/metrics.h"

#include <exception>
#include <utility>

#include <prometheus/exposer.h>
#include <prometheus/metric_family.h>
#include <prometheus/text_serializer.h>

#include "absl/strings/str_cat.h"

namespace blendseg::server {
namespace {

// From a millisecond for a small mesh's stage to minutes for a big one's.
const prometheus::Histogram::BucketBoundaries& DurationBuckets() {
  static const auto* const buckets = new prometheus::Histogram::BucketBoundaries{
      0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5,
      1,     2.5,    5,     10,   25,    60,   150, 300,  600};
  return *buckets;
}

prometheus::MetricFamily Gauge(std::string name, std::string help, double value) {
  prometheus::MetricFamily family;
  family.name = std::move(name);
  family.help = std::move(help);
  family.type = prometheus::MetricType::Gauge;
  family.metric.emplace_back();
  family.metric.back().gauge.value = value;
  return family;
}

}  // namespace

ServerMetrics::ServerMetrics(std::function<ServerLoad()> load)
    : load_(std::move(load)),
      registry_(std::make_shared<prometheus::Registry>()),
      requests_(prometheus::BuildCounter()
                    .Name("blendseg_requests_total")
                    .Help("blendseg.v1 calls by RPC and final gRPC status code")
                    .Register(*registry_)),
      request_seconds_(prometheus::BuildHistogram()
                           .Name("blendseg_request_duration_seconds")
                           .Help("Time from receiving a call to its final status, by RPC")
                           .Register(*registry_)),
      stage_seconds_(prometheus::BuildHistogram()
                         .Name("blendseg_stage_duration_seconds")
                         .Help("Time of each pipeline stage run, by stage")
                         .Register(*registry_)),
      rejections_(prometheus::BuildCounter()
                      .Name("blendseg_rejections_total")
                      .Help("Segment calls refused before their pipeline ran, by reason")
                      .Register(*registry_)),
      cancellations_(prometheus::BuildCounter()
                         .Name("blendseg_cancellations_total")
                         .Help("Calls that ended cancelled by the client or past their deadline")
                         .Register(*registry_)),
      faces_(prometheus::BuildCounter()
                 .Name("blendseg_faces_processed_total")
                 .Help("Faces of the input meshes of Segment and Edit calls that succeeded")
                 .Register(*registry_)
                 .Add({})),
      // Every label value exists from the start, so that rate() sees 0
      // rather than no series.
      rejected_queue_full_(rejections_.Add({{"reason", "queue_full"}})),
      rejected_too_large_(rejections_.Add({{"reason", "too_large"}})),
      rejected_memory_(rejections_.Add({{"reason", "memory"}})),
      cancelled_(cancellations_.Add({{"reason", "cancelled"}})),
      deadline_exceeded_(cancellations_.Add({{"reason", "deadline_exceeded"}})) {}

ServerMetrics::~ServerMetrics() = default;

void ServerMetrics::RecordRequest(std::string_view rpc, absl::StatusCode code, double seconds) {
  const std::string rpc_name(rpc);
  requests_.Add({{"rpc", rpc_name}, {"code", absl::StatusCodeToString(code)}}).Increment();
  request_seconds_.Add({{"rpc", rpc_name}}, DurationBuckets()).Observe(seconds);
  if (code == absl::StatusCode::kCancelled) cancelled_.Increment();
  if (code == absl::StatusCode::kDeadlineExceeded) deadline_exceeded_.Increment();
}

void ServerMetrics::RecordStages(const std::vector<StageTiming>& timings) {
  for (const StageTiming& timing : timings) {
    stage_seconds_.Add({{"stage", std::string(StageName(timing.stage))}}, DurationBuckets())
        .Observe(timing.ms / 1000.0);
  }
}

void ServerMetrics::RecordFacesProcessed(uint64_t faces) {
  faces_.Increment(static_cast<double>(faces));
}

void ServerMetrics::RecordRejection(Rejection reason) {
  switch (reason) {
    case Rejection::kQueueFull: rejected_queue_full_.Increment(); break;
    case Rejection::kTooLarge: rejected_too_large_.Increment(); break;
    case Rejection::kMemory: rejected_memory_.Increment(); break;
  }
}

std::vector<prometheus::MetricFamily> ServerMetrics::Collect() const {
  std::vector<prometheus::MetricFamily> families = registry_->Collect();
  const ServerLoad load = load_ ? load_() : ServerLoad{};
  families.push_back(Gauge("blendseg_jobs_queued", "Segment jobs waiting for a worker",
                           static_cast<double>(load.jobs_queued)));
  families.push_back(Gauge("blendseg_jobs_running", "Segment jobs running on a worker",
                           static_cast<double>(load.jobs_running)));
  families.push_back(Gauge("blendseg_memory_reserved_bytes",
                           "Estimated peak memory of the queued and running jobs",
                           static_cast<double>(load.memory_reserved_bytes)));
  families.push_back(Gauge("blendseg_memory_budget_bytes",
                           "Memory budget of the jobs (0 = no memory guard)",
                           static_cast<double>(load.memory_budget_bytes)));
  return families;
}

std::string ServerMetrics::Serialize() const {
  return prometheus::TextSerializer().Serialize(Collect());
}

absl::StatusOr<std::unique_ptr<MetricsEndpoint>> MetricsEndpoint::Start(
    const std::string& listen, const std::shared_ptr<prometheus::Collectable>& collectable) {
  const size_t colon = listen.rfind(':');
  if (listen.empty() || colon == std::string::npos || colon == 0 || colon + 1 == listen.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("metrics address '", listen, "' is not HOST:PORT"));
  }
  std::unique_ptr<prometheus::Exposer> exposer;
  try {
    // Two threads: scrapes are rare and cheap.
    exposer = std::make_unique<prometheus::Exposer>(listen, 2);
  } catch (const std::exception& e) {
    return absl::UnavailableError(
        absl::StrCat("cannot serve metrics on ", listen, ": ", e.what()));
  }
  const std::vector<int> ports = exposer->GetListeningPorts();
  if (ports.empty() || ports.front() <= 0) {
    return absl::UnavailableError(absl::StrCat("cannot serve metrics on ", listen));
  }
  exposer->RegisterCollectable(collectable);
  return std::unique_ptr<MetricsEndpoint>(new MetricsEndpoint(std::move(exposer), ports.front()));
}

MetricsEndpoint::MetricsEndpoint(std::unique_ptr<prometheus::Exposer> exposer, int port)
    : exposer_(std::move(exposer)), port_(port) {}

MetricsEndpoint::~MetricsEndpoint() = default;

}  // namespace blendseg::server
