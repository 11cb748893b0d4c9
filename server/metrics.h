// metrics.h: the server's Prometheus metrics (prometheus-cpp, Debian's
// prometheus-cpp-dev) and the HTTP endpoint that serves them.
//
// Metrics (all prefixed blendseg_):
//   requests_total{rpc,code}               counter, every blendseg.v1 call
//   request_duration_seconds{rpc}          histogram, receipt to final status
//   stage_duration_seconds{stage}          histogram, each pipeline stage run
//   faces_processed_total                  counter, input faces of successful
//                                          Segment and Edit calls
//   rejections_total{reason}               counter, Segment and Edit calls refused:
//                                          queue_full | too_large | memory
//   cancellations_total{reason}            counter, cancelled | deadline_exceeded
//   jobs_queued, jobs_running              gauges, Segment and Edit jobs, read at
//                                          scrape time
//   memory_reserved_bytes, memory_budget_bytes   gauges (budget 0 = guard off)
#ifndef BLENDSEG_SERVER_METRICS_H_
#define BLENDSEG_SERVER_METRICS_H_

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <prometheus/collectable.h>
#include <prometheus/counter.h>
#include <prometheus/family.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/stage.h"

namespace prometheus {
class Exposer;
}

namespace blendseg::server {

// Why a Segment or Edit call was refused before its job ran.
enum class Rejection {
  kQueueFull,  // every worker busy and the queue full
  kTooLarge,   // more faces than --max-faces
  kMemory,     // its memory estimate does not fit the budget
};

// ServerLoad is what the gauges report, read on every scrape.
struct ServerLoad {
  size_t jobs_queued = 0;
  size_t jobs_running = 0;
  uint64_t memory_reserved_bytes = 0;
  uint64_t memory_budget_bytes = 0;
};

// ServerMetrics records the service's events. Thread-safe. It is itself the
// Collectable the endpoint serves, so it must be held by a shared_ptr.
class ServerMetrics final : public prometheus::Collectable {
 public:
  // `load` is called on every Collect() (from the endpoint's threads) and
  // must be thread-safe; empty = gauges report 0.
  explicit ServerMetrics(std::function<ServerLoad()> load = nullptr);
  ~ServerMetrics() override;

  // RecordRequest counts one finished call of `rpc` ("Segment",
  // "GetServerInfo", "Edit") with its final code and duration; CANCELLED
  // and DEADLINE_EXCEEDED also count as cancellations.
  void RecordRequest(std::string_view rpc, absl::StatusCode code, double seconds);
  // RecordStages observes every stage timing of one job.
  void RecordStages(const std::vector<StageTiming>& timings);
  void RecordFacesProcessed(uint64_t faces);
  void RecordRejection(Rejection reason);

  std::vector<prometheus::MetricFamily> Collect() const override;

  // Serialize is Collect() in the Prometheus text format.
  std::string Serialize() const;

 private:
  const std::function<ServerLoad()> load_;
  const std::shared_ptr<prometheus::Registry> registry_;
  prometheus::Family<prometheus::Counter>& requests_;
  prometheus::Family<prometheus::Histogram>& request_seconds_;
  prometheus::Family<prometheus::Histogram>& stage_seconds_;
  prometheus::Family<prometheus::Counter>& rejections_;
  prometheus::Family<prometheus::Counter>& cancellations_;
  prometheus::Counter& faces_;
  prometheus::Counter& rejected_queue_full_;
  prometheus::Counter& rejected_too_large_;
  prometheus::Counter& rejected_memory_;
  prometheus::Counter& cancelled_;
  prometheus::Counter& deadline_exceeded_;
};

// MetricsEndpoint serves a Collectable as text at http://HOST:PORT/metrics.
class MetricsEndpoint {
 public:
  // Start binds `listen` (HOST:PORT; port 0 picks a free port).
  // INVALID_ARGUMENT for a malformed address, UNAVAILABLE if it cannot bind.
  static absl::StatusOr<std::unique_ptr<MetricsEndpoint>> Start(
      const std::string& listen, const std::shared_ptr<prometheus::Collectable>& collectable);
  // Stops serving and closes the port: within milliseconds, unless a scrape
  // is in progress.
  ~MetricsEndpoint();

  // The port actually bound.
  int port() const { return port_; }

 private:
  MetricsEndpoint(std::unique_ptr<prometheus::Exposer> exposer, int port, std::string wake_host);
  std::unique_ptr<prometheus::Exposer> exposer_;
  int port_;
  // A numeric address of the listening socket (loopback for a wildcard
  // bind) that the destructor connects to; empty if the host did not
  // resolve.
  std::string wake_host_;
};

}  // namespace blendseg::server

#endif  // BLENDSEG_SERVER_METRICS_H_
