#include "server/metrics.h"

#include <netdb.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <chrono>
#include <condition_variable>
#include <exception>
#include <mutex>
#include <system_error>
#include <thread>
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

// AddressInfo owns a getaddrinfo() result.
struct AddressInfo {
  addrinfo* list = nullptr;
  ~AddressInfo() {
    if (list != nullptr) freeaddrinfo(list);
  }
};

// WakeHost is a numeric address to connect to the listener on: a wildcard
// bind's loopback, otherwise `host` resolved (now, not at shutdown) as
// civetweb does, IPv6 when bracketed, IPv4 otherwise. Empty if it does not
// resolve.
std::string WakeHost(std::string host, int port) {
  const bool ipv6 = host.size() >= 2 && host.front() == '[' && host.back() == ']';
  if (ipv6) host = host.substr(1, host.size() - 2);
  if (host == "0.0.0.0") return "127.0.0.1";
  if (host == "::") return "::1";
  addrinfo hints{};
  hints.ai_family = ipv6 ? AF_INET6 : AF_INET;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_NUMERICSERV;
  AddressInfo found;
  if (getaddrinfo(host.c_str(), std::to_string(port).c_str(), &hints, &found.list) != 0 ||
      found.list == nullptr) {
    return {};
  }
  char numeric[NI_MAXHOST];
  if (getnameinfo(found.list->ai_addr, found.list->ai_addrlen, numeric, sizeof(numeric), nullptr,
                  0, NI_NUMERICHOST) != 0) {
    return {};
  }
  return numeric;
}

// Knock connects to `address` and closes the connection at once; failures
// (the listener already closed) are of no interest.
void Knock(const addrinfo& address) {
  const int fd = ::socket(address.ai_family, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return;
  timeval timeout{};
  timeout.tv_usec = 100'000;  // bounds connect() too, on Linux
  ::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &timeout, sizeof(timeout));
  (void)::connect(fd, address.ai_addr, address.ai_addrlen);
  ::close(fd);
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
                      .Help("Segment and Edit calls refused before their job ran, by reason")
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
  families.push_back(Gauge("blendseg_jobs_queued", "Segment and Edit jobs waiting for a worker",
                           static_cast<double>(load.jobs_queued)));
  families.push_back(Gauge("blendseg_jobs_running", "Segment and Edit jobs running on a worker",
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
  std::string wake_host = WakeHost(listen.substr(0, colon), ports.front());
  return std::unique_ptr<MetricsEndpoint>(
      new MetricsEndpoint(std::move(exposer), ports.front(), std::move(wake_host)));
}

MetricsEndpoint::MetricsEndpoint(std::unique_ptr<prometheus::Exposer> exposer, int port,
                                 std::string wake_host)
    : exposer_(std::move(exposer)), port_(port), wake_host_(std::move(wake_host)) {}

MetricsEndpoint::~MetricsEndpoint() {
  // civetweb's listener thread looks at its stop flag only between polls of
  // the listening socket, which time out every 2 s (SOCKET_TIMEOUT_QUANTUM,
  // compiled into libcivetweb, no option): left alone, ~Exposer (mg_stop:
  // set the flag, join the threads) takes up to 2 s. A connection ends the
  // poll at once. The flag is set inside ~Exposer, so that runs on a helper
  // thread while this one connects every few milliseconds until it returns;
  // connections that come before the flag are served as empty requests.
  addrinfo hints{};
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_NUMERICHOST | AI_NUMERICSERV;
  AddressInfo wake;
  if (wake_host_.empty() || getaddrinfo(wake_host_.c_str(), std::to_string(port_).c_str(),
                                        &hints, &wake.list) != 0) {
    return;  // ~Exposer, the slow way
  }
  std::mutex mu;
  std::condition_variable cv;
  bool stopped = false;
  std::thread stopper;
  try {
    stopper = std::thread([&] {
      exposer_.reset();
      std::lock_guard<std::mutex> lock(mu);
      stopped = true;
      cv.notify_all();
    });
  } catch (const std::system_error&) {
    return;  // no thread to spare: ~Exposer, the slow way
  }
  constexpr auto kKnockInterval = std::chrono::milliseconds(5);
  std::unique_lock<std::mutex> lock(mu);
  while (!cv.wait_for(lock, kKnockInterval, [&] { return stopped; })) {
    lock.unlock();
    Knock(*wake.list);
    lock.lock();
  }
  lock.unlock();
  stopper.join();
}

}  // namespace blendseg::server
