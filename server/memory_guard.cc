#include "server/memory_guard.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <system_error>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/strip.h"

namespace blendseg::server {
namespace {

constexpr uint64_t kMaxBytes = std::numeric_limits<uint64_t>::max();

// cgroup v1 reports "no limit" as a page-rounded LONG_MAX; anything this
// large is no limit.
constexpr uint64_t kUnlimitedFloor = uint64_t{1} << 60;

std::optional<std::string> ReadFirstLine(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  if (!in || !std::getline(in, line)) return std::nullopt;
  return std::string(absl::StripAsciiWhitespace(line));
}

std::optional<uint64_t> ParseLimit(const std::optional<std::string>& text) {
  if (!text.has_value() || *text == "max") return std::nullopt;
  uint64_t value = 0;
  if (!absl::SimpleAtoi(*text, &value) || value == 0 || value >= kUnlimitedFloor) {
    return std::nullopt;
  }
  return value;
}

// The v2 cgroup path of this process: the "0::/path" line.
std::optional<std::string> UnifiedCgroupPath(const std::string& proc_self_cgroup) {
  std::ifstream in(proc_self_cgroup);
  std::string line;
  while (std::getline(in, line)) {
    if (absl::StartsWith(line, "0::")) return line.substr(3);
  }
  return std::nullopt;
}

}  // namespace

uint64_t EstimateJobBytes(uint64_t faces) { return EstimateJobBytes(JobSize{faces}); }

uint64_t EstimateJobBytes(const JobSize& size) {
  // Every product below stays far from overflow up to this many elements.
  constexpr uint64_t kMaxCount = uint64_t{1} << 40;
  if (size.faces > kMaxCount || size.vertices > kMaxCount) return kMaxBytes;
  const uint64_t extra_vertices = size.vertices > size.faces / 2 ? size.vertices - size.faces / 2 : 0;
  const uint64_t segment =
      kJobBaseBytes + kJobBytesPerFace * size.faces + kJobBytesPerVertex * extra_vertices;
  return size.kind == JobKind::kEdit ? kEditBaseBytes + kEditFactor * segment : segment;
}

std::string FormatBytes(uint64_t bytes) {
  return absl::StrFormat("%.1f MiB (%d bytes)", static_cast<double>(bytes) / (1 << 20), bytes);
}

std::optional<uint64_t> ParseByteSize(std::string_view text) {
  std::string lower = absl::AsciiStrToLower(absl::string_view(text.data(), text.size()));
  absl::string_view rest = lower;
  // Split the number from the unit.
  size_t digits = 0;
  while (digits < rest.size() && (std::isdigit(static_cast<unsigned char>(rest[digits])) ||
                                  rest[digits] == '.')) {
    ++digits;
  }
  const absl::string_view number = rest.substr(0, digits);
  absl::string_view unit = rest.substr(digits);
  if (number.empty()) return std::nullopt;
  if (absl::EndsWith(unit, "ib")) {
    unit.remove_suffix(2);
    if (unit.empty()) return std::nullopt;  // "ib" alone is no unit
  } else if (absl::EndsWith(unit, "b")) {
    unit.remove_suffix(1);
  }
  int shift = 0;
  if (unit == "k") {
    shift = 10;
  } else if (unit == "m") {
    shift = 20;
  } else if (unit == "g") {
    shift = 30;
  } else if (unit == "t") {
    shift = 40;
  } else if (!unit.empty()) {
    return std::nullopt;
  }
  if (number.find('.') == absl::string_view::npos) {
    uint64_t value = 0;
    const auto [ptr, ec] = std::from_chars(number.data(), number.data() + number.size(), value);
    if (ec != std::errc() || ptr != number.data() + number.size()) return std::nullopt;
    if (shift > 0 && value > (kMaxBytes >> shift)) return std::nullopt;
    return value << shift;
  }
  double value = 0;
  if (!absl::SimpleAtod(number, &value) || !std::isfinite(value) || value < 0) return std::nullopt;
  const double bytes = std::ldexp(value, shift);
  if (bytes >= 18446744073709551615.0) return std::nullopt;
  return static_cast<uint64_t>(bytes);
}

std::optional<uint64_t> CgroupMemoryLimit(const std::string& root,
                                          const std::string& proc_self_cgroup) {
  // v2: the process's own cgroup (without a cgroup namespace the root's
  // memory.max does not exist), then the root (inside a container with a
  // cgroup namespace the root is the container's cgroup).
  if (const std::optional<std::string> path = UnifiedCgroupPath(proc_self_cgroup);
      path.has_value() && *path != "/") {
    if (std::optional<std::string> max = ReadFirstLine(absl::StrCat(root, *path, "/memory.max"))) {
      return ParseLimit(max);
    }
  }
  if (std::optional<std::string> max = ReadFirstLine(absl::StrCat(root, "/memory.max"))) {
    return ParseLimit(max);
  }
  return ParseLimit(ReadFirstLine(absl::StrCat(root, "/memory/memory.limit_in_bytes")));
}

std::optional<uint64_t> PhysicalMemory(const std::string& meminfo) {
  std::ifstream in(meminfo);
  std::string line;
  while (std::getline(in, line)) {
    if (!absl::StartsWith(line, "MemTotal:")) continue;
    absl::string_view rest = absl::StripAsciiWhitespace(absl::string_view(line).substr(9));
    if (!absl::ConsumeSuffix(&rest, "kB")) return std::nullopt;
    uint64_t kib = 0;
    if (!absl::SimpleAtoi(absl::StripAsciiWhitespace(rest), &kib) || kib == 0 ||
        kib > (kMaxBytes >> 10)) {
      return std::nullopt;
    }
    return kib << 10;
  }
  return std::nullopt;
}

uint64_t DefaultMemoryBudget(std::optional<uint64_t> cgroup_limit,
                             std::optional<uint64_t> physical_memory) {
  if (cgroup_limit.has_value()) {
    const uint64_t limit =
        physical_memory.has_value() ? std::min(*cgroup_limit, *physical_memory) : *cgroup_limit;
    return limit / 5 * 4;
  }
  if (physical_memory.has_value()) return *physical_memory / 2;
  return 0;
}

MemoryGuard::Reservation::Reservation(Reservation&& other) noexcept
    : guard_(std::exchange(other.guard_, nullptr)), bytes_(std::exchange(other.bytes_, 0)) {}

MemoryGuard::Reservation& MemoryGuard::Reservation::operator=(Reservation&& other) noexcept {
  if (this != &other) {
    Release();
    guard_ = std::exchange(other.guard_, nullptr);
    bytes_ = std::exchange(other.bytes_, 0);
  }
  return *this;
}

void MemoryGuard::Reservation::Release() {
  if (guard_ == nullptr) return;
  guard_->Give(bytes_);
  guard_ = nullptr;
  bytes_ = 0;
}

absl::Status MemoryGuard::Reservation::Resize(const JobSize& size) {
  if (guard_ == nullptr) return absl::FailedPreconditionError("the reservation is not held");
  const uint64_t faces = size.faces;
  const uint64_t wanted = EstimateJobBytes(size);
  if (wanted <= bytes_) {
    // Shrinking always fits; hand the difference back.
    std::lock_guard<std::mutex> lock(guard_->mu_);
    guard_->reserved_ -= bytes_ - wanted;
    bytes_ = wanted;
    return absl::OkStatus();
  }
  if (absl::Status s = guard_->Grow(bytes_, wanted - bytes_, faces, /*new_reservation=*/false);
      !s.ok()) {
    return s;
  }
  bytes_ = wanted;
  return absl::OkStatus();
}

absl::StatusOr<MemoryGuard::Reservation> MemoryGuard::Reserve(const JobSize& size) {
  const uint64_t bytes = EstimateJobBytes(size);
  if (absl::Status s = Grow(0, bytes, size.faces, /*new_reservation=*/true); !s.ok()) return s;
  return Reservation(this, bytes);
}

absl::Status MemoryGuard::Grow(uint64_t current, uint64_t more, uint64_t faces,
                               bool new_reservation) {
  const uint64_t total = current + more;
  const std::string what =
      faces > 0 ? absl::StrCat("a mesh of ", faces, " faces needs an estimated ")
                : std::string("a job needs at least ");
  if (budget_ > 0 && total > budget_) {
    return absl::ResourceExhaustedError(absl::StrCat(what, FormatBytes(total),
                                                     " of memory, more than the whole memory "
                                                     "budget of ",
                                                     FormatBytes(budget_)));
  }
  std::lock_guard<std::mutex> lock(mu_);
  if (budget_ > 0 && more > budget_ - reserved_) {
    const uint64_t others = reserved_ - current;
    const size_t other_jobs = reservations_ - (new_reservation ? 0 : 1);
    return absl::ResourceExhaustedError(absl::StrCat(
        what, FormatBytes(total), " of memory; ", FormatBytes(others), " of the ",
        FormatBytes(budget_), " memory budget is reserved by ", other_jobs,
        " queued or running jobs; retry later"));
  }
  reserved_ += more;
  if (new_reservation) ++reservations_;
  return absl::OkStatus();
}

void MemoryGuard::Give(uint64_t bytes) {
  std::lock_guard<std::mutex> lock(mu_);
  reserved_ -= bytes;
  --reservations_;
}

uint64_t MemoryGuard::reserved() const {
  std::lock_guard<std::mutex> lock(mu_);
  return reserved_;
}

size_t MemoryGuard::reservations() const {
  std::lock_guard<std::mutex> lock(mu_);
  return reservations_;
}

}  // namespace blendseg::server
