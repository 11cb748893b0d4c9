// metrics_scrape.h: a minimal HTTP/1.0 GET over loopback and a parser of
// the Prometheus text format, for the tests that scrape /metrics.
#ifndef BLENDSEG_TESTS_SERVER_METRICS_SCRAPE_H_
#define BLENDSEG_TESTS_SERVER_METRICS_SCRAPE_H_

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <cstdio>
#include <map>
#include <sstream>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"

namespace blendseg::testing {

struct HttpResponse {
  int status = 0;
  std::string body;
};

// HttpGet sends "GET path HTTP/1.0" to 127.0.0.1:port and reads the answer
// to the end (the server closes an HTTP/1.0 connection); every socket
// operation times out after a few seconds.
inline absl::StatusOr<HttpResponse> HttpGet(int port, const std::string& path) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return absl::InternalError("socket() failed");
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  timeval timeout{};
  timeout.tv_sec = 5;
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof(timeout));
  ::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &timeout, sizeof(timeout));
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<const sockaddr*>(&address), sizeof(address)) != 0) {
    return absl::UnavailableError(absl::StrCat("cannot connect to port ", port));
  }
  const std::string request = absl::StrCat("GET ", path, " HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n");
  if (::send(fd, request.data(), request.size(), 0) != static_cast<ssize_t>(request.size())) {
    return absl::UnavailableError("send failed");
  }
  std::string raw;
  char buffer[8192];
  for (;;) {
    const ssize_t n = ::recv(fd, buffer, sizeof(buffer), 0);
    if (n < 0) return absl::DeadlineExceededError("recv failed or timed out");
    if (n == 0) break;
    raw.append(buffer, static_cast<size_t>(n));
  }
  HttpResponse response;
  if (std::sscanf(raw.c_str(), "HTTP/%*s %d", &response.status) != 1) {
    return absl::DataLossError(absl::StrCat("not an HTTP response: ", raw.substr(0, 80)));
  }
  const size_t body = raw.find("\r\n\r\n");
  if (body != std::string::npos) response.body = raw.substr(body + 4);
  return response;
}

// ParseSamples maps every sample line of the text format ("name{labels}
// value") to its value.
inline std::map<std::string, double> ParseSamples(const std::string& text) {
  std::map<std::string, double> samples;
  std::istringstream lines(text);
  std::string line;
  while (std::getline(lines, line)) {
    if (line.empty() || line[0] == '#') continue;
    const size_t space = line.rfind(' ');
    if (space == std::string::npos) continue;
    samples[line.substr(0, space)] = std::stod(line.substr(space + 1));
  }
  return samples;
}

// SampleOf is one series of a scrape of /metrics on `port`; -1 when the
// scrape fails or the series is absent.
inline double SampleOf(int port, const std::string& series) {
  absl::StatusOr<HttpResponse> response = HttpGet(port, "/metrics");
  if (!response.ok() || response->status != 200) return -1;
  const std::map<std::string, double> samples = ParseSamples(response->body);
  const auto it = samples.find(series);
  return it == samples.end() ? -1 : it->second;
}

// The series names of blendseg_requests_total for an RPC ("Segment",
// "Edit") and status code, and of blendseg_cancellations_total for a reason.
inline std::string RequestsSeries(const char* rpc, const char* code) {
  return absl::StrCat("blendseg_requests_total{code=\"", code, "\",rpc=\"", rpc, "\"}");
}
inline std::string CancellationsSeries(const char* reason) {
  return absl::StrCat("blendseg_cancellations_total{reason=\"", reason, "\"}");
}

}  // namespace blendseg::testing

#endif  // BLENDSEG_TESTS_SERVER_METRICS_SCRAPE_H_
