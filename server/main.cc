// blendseg-server: the blendseg gRPC service.
//
// Usage: blendseg-server [--listen HOST:PORT] [--workers N] [--max-queue N]
//          [--max-message-bytes N] [--max-faces N] [--shutdown-grace-ms N]
//          [--log-level LEVEL]
// On start it prints "blendseg-server listening on HOST:PORT" to stdout (the
// port actually bound, useful with port 0). Logs go to stderr. SIGTERM or
// SIGINT shut it down gracefully (exit 0). Bad flags exit 2, a server that
// cannot start exits 1.
#include <pthread.h>
#include <signal.h>

#include <charconv>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "server/server.h"

namespace {

constexpr char kUsage[] =
    "Usage: blendseg-server [flags]\n"
    "\n"
    "Serves blendseg.v1.BlendSegService (plus grpc.health.v1 and server reflection).\n"
    "\n"
    "Flags (--flag VALUE or --flag=VALUE):\n"
    "  --listen HOST:PORT         address to listen on; port 0 picks a free port\n"
    "                             (default 127.0.0.1:50051)\n"
    "  --workers N                worker threads that run jobs; 0 = number of cores\n"
    "                             (default 0)\n"
    "  --max-queue N              jobs that may wait for a worker (default 16)\n"
    "  --max-message-bytes N      largest request/response message (default 268435456)\n"
    "  --max-faces N              largest mesh accepted, in faces (default 5000000)\n"
    "  --shutdown-grace-ms N      on SIGTERM/SIGINT, how long running jobs may finish\n"
    "                             before they are cancelled (default 10000)\n"
    "  --log-level LEVEL          trace, debug, info, warn, error, critical or off\n"
    "                             (default info)\n"
    "  --help                     print this help and exit\n";

struct Flags {
  blendseg::server::ServerConfig config;
  spdlog::level::level_enum log_level = spdlog::level::info;
  bool help = false;
};

// ParseInt parses all of `text` as a base-10 integer in [min, max].
template <typename T>
std::optional<T> ParseInt(std::string_view text, T min, T max) {
  T value{};
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  if (ec != std::errc() || ptr != end || value < min || value > max) return std::nullopt;
  return value;
}

std::optional<spdlog::level::level_enum> ParseLevel(std::string_view text) {
  static constexpr std::pair<std::string_view, spdlog::level::level_enum> kLevels[] = {
      {"trace", spdlog::level::trace}, {"debug", spdlog::level::debug},
      {"info", spdlog::level::info},   {"warn", spdlog::level::warn},
      {"error", spdlog::level::err},   {"critical", spdlog::level::critical},
      {"off", spdlog::level::off}};
  for (const auto& [name, level] : kLevels) {
    if (text == name) return level;
  }
  return std::nullopt;
}

// ParseFlags fills `flags` from argv; on a bad flag it writes the reason to
// `error` and returns false.
bool ParseFlags(int argc, char** argv, Flags* flags, std::string* error) {
  for (int i = 1; i < argc; ++i) {
    std::string_view arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      flags->help = true;
      continue;
    }
    if (arg.substr(0, 2) != "--") {
      *error = "unexpected argument '" + std::string(arg) + "'";
      return false;
    }
    std::string_view name = arg.substr(2);
    std::string_view value;
    bool has_value = false;
    if (const size_t eq = name.find('='); eq != std::string_view::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
      has_value = true;
    }
    auto take_value = [&]() -> bool {
      if (has_value) return true;
      if (i + 1 >= argc) {
        *error = "flag --" + std::string(name) + " needs a value";
        return false;
      }
      value = argv[++i];
      has_value = true;
      return true;
    };
    auto bad_value = [&](const char* expected) {
      *error = "bad value '" + std::string(value) + "' for --" + std::string(name) + ": expected " +
               expected;
      return false;
    };
    blendseg::server::ServerConfig& config = flags->config;
    if (name == "listen") {
      if (!take_value()) return false;
      if (value.empty() || value.rfind(':') == std::string_view::npos) {
        return bad_value("HOST:PORT");
      }
      config.listen = std::string(value);
    } else if (name == "workers") {
      if (!take_value()) return false;
      const auto v = ParseInt<int>(value, 0, 4096);
      if (!v) return bad_value("an integer in 0..4096");
      config.workers = *v;
    } else if (name == "max-queue") {
      if (!take_value()) return false;
      const auto v = ParseInt<int>(value, 0, 1'000'000);
      if (!v) return bad_value("an integer in 0..1000000");
      config.max_queue = *v;
    } else if (name == "max-message-bytes") {
      if (!take_value()) return false;
      const auto v = ParseInt<int64_t>(value, 65536, 2147483647);
      if (!v) return bad_value("an integer in 65536..2147483647");
      config.max_message_bytes = *v;
    } else if (name == "max-faces") {
      if (!take_value()) return false;
      const auto v = ParseInt<uint64_t>(value, 1, 2147483647);
      if (!v) return bad_value("an integer in 1..2147483647");
      config.max_faces = *v;
    } else if (name == "shutdown-grace-ms") {
      if (!take_value()) return false;
      const auto v = ParseInt<int64_t>(value, 0, 86'400'000);
      if (!v) return bad_value("an integer in 0..86400000");
      config.shutdown_grace = std::chrono::milliseconds(*v);
    } else if (name == "log-level") {
      if (!take_value()) return false;
      const auto level = ParseLevel(value);
      if (!level) return bad_value("trace, debug, info, warn, error, critical or off");
      flags->log_level = *level;
    } else {
      *error = "unknown flag --" + std::string(name);
      return false;
    }
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  // Block the shutdown signals before any thread starts, so that every
  // thread inherits the mask and only sigwait() below receives them.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  if (pthread_sigmask(SIG_BLOCK, &signals, nullptr) != 0) {
    std::fprintf(stderr, "blendseg-server: cannot block signals\n");
    return 1;
  }

  Flags flags;
  std::string error;
  if (!ParseFlags(argc, argv, &flags, &error)) {
    std::fprintf(stderr, "blendseg-server: %s\n\n%s", error.c_str(), kUsage);
    return 2;
  }
  if (flags.help) {
    std::fputs(kUsage, stdout);
    return 0;
  }

  spdlog::set_default_logger(spdlog::stderr_color_mt("blendseg-server"));
  spdlog::set_level(flags.log_level);

  auto server = blendseg::server::BlendSegServer::Start(flags.config);
  if (!server.ok()) {
    spdlog::critical("cannot start: {}", server.status().ToString());
    std::fprintf(stderr, "blendseg-server: %s\n", server.status().ToString().c_str());
    return 1;
  }
  const std::string& listen = flags.config.listen;
  const std::string host = listen.substr(0, listen.rfind(':'));
  std::printf("blendseg-server listening on %s:%d\n", host.c_str(), (*server)->port());
  std::fflush(stdout);

  int received = 0;
  if (sigwait(&signals, &received) != 0) {
    spdlog::error("sigwait failed; shutting down");
  } else {
    spdlog::info("received {}; shutting down", received == SIGTERM ? "SIGTERM" : "SIGINT");
  }
  (*server)->Shutdown();
  return 0;
}
