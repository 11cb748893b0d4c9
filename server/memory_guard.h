// memory_guard.h: admission by estimated peak memory, so that a burst of
// large meshes is refused with RESOURCE_EXHAUSTED instead of running the
// server out of memory (and into the OOM killer, which would end every job
// at once).
//
// Every Segment and Edit job reserves its estimated peak memory before it
// is queued and keeps it until it ends in any way; a job whose estimate,
// added to the reservations of the queued and running jobs, exceeds the
// budget is refused. A Draco mesh's counts are only read on the worker: it
// is queued with the base estimate and grows its reservation to the
// estimate for the counts its header declares before decoding (and fails
// there with the same RESOURCE_EXHAUSTED if that does not fit).
//
// The reservation is also the job's limit: the job runs under a
// MemoryAccount of that size (lib/common/memory_account.h, counted by
// server/allocation_tracking.cc), so a job whose real allocations pass its
// estimate fails alone, with RESOURCE_EXHAUSTED naming the stage, and the
// sum of the jobs' memory stays within the budget.
#ifndef BLENDSEG_SERVER_MEMORY_GUARD_H_
#define BLENDSEG_SERVER_MEMORY_GUARD_H_

#include <cstddef>
#include <cstdint>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace blendseg::server {

// The estimate is kJobBaseBytes + kJobBytesPerFace * faces. Measured with
// tests/server/measure_memory.sh [--raw] (fresh blendseg-server --workers 1,
// one request with default options; VmHWM after the call minus VmHWM once
// serving, ~19 MB). Draco = `blendseg segment` (16-bit positions), raw = a
// RawMesh request (raw_segment_tool). Peaks in KiB:
//
//   mesh                     faces     Draco      raw   Draco KiB/face
//   puck (make_testdata)     2,400     3,148
//   boss (make_testdata)     3,216     3,472
//   roundbox (make_test.)    4,736     3,908
//   chamfer_block           38,318    17,452              0.455
//   bracket                 40,262    18,028              0.448
//   cone_shaft              40,334    17,924              0.444
//   boss_plate              40,802    18,268   18,364     0.448
//   boss_plate_250k        253,144   103,300  106,264     0.408
//   roundbox_big (--big)   499,392   198,088  206,648     0.397
//   roundbox_big (--big)   995,328   393,040  410,060     0.395
//
// Least squares over 40K..1M faces: 402 bytes/face + 2.4 MiB for Draco,
// 420 bytes/face for raw (the request held as parsed floats and varints).
// The constants add ~15% on top: the estimate is 1.15x (1M faces, raw) to
// 1.3x (40K, Draco) the measured peaks above.
inline constexpr uint64_t kJobBaseBytes = uint64_t{4} << 20;
inline constexpr uint64_t kJobBytesPerFace = 480;

// Since the estimate is also the job's enforced limit (a job whose C++
// allocations would pass it is stopped with RESOURCE_EXHAUSTED), it counts
// vertices too: the per-face figure above is for V ~ F/2, so a mesh is
// charged kJobBytesPerFace per face plus kJobBytesPerVertex per vertex
// beyond F/2 (a mesh of many loose vertices costs more than its faces say).
inline constexpr uint64_t kJobBytesPerVertex = 160;

// The job's limit is its C++ allocations (the account), ~85% of the VmHWM
// figures above. Accounted peaks in KiB, `measure_memory.sh [--edit OP]`:
//
//   mesh                  faces  segment  edit: up to the edit stage / job
//   bracket_cad             460      205  (sharpen: runs away; stopped)
//   rounded_block_cad     1,052      497  sharpen (35,870 faces out) 20,273 / 20,273
//   dome_block_cad        1,946      877  sharpen 2,095 / 2,095
//   bracket              40,262   16,510  sharpen 16,510 / 18,878
//   boss_plate           40,802   16,684  scale=2 16,684 / 18,633
//   boss_plate_sharp     41,116   16,894  add-blends=2 20,276 / 20,276
//   boss_plate_250k     253,144   83,127  scale=2 87,180 / 94,665
//
// An Edit job segments the mesh, builds a CGAL surface mesh of the whole
// part beside that segmentation, re-triangulates the edit zone and segments
// the edited mesh while the first result is still held: ~1.1x a Segment
// job of the same mesh, but the edit stage of a coarse CAD mesh can make
// 35x its faces (rounded_block_cad: 20 MB for 1,052 faces). So an edit is
// estimated at kEditFactor times the Segment estimate (of the larger of
// the input and, once known, the edited mesh) plus kEditBaseBytes, which
// is there for such zones (a 17 MiB reservation stopped rounded_block_cad).
inline constexpr uint64_t kEditFactor = 2;
inline constexpr uint64_t kEditBaseBytes = uint64_t{32} << 20;

enum class JobKind { kSegment, kEdit };

// JobSize is what the estimate depends on; vertices 0 = unknown (F/2
// assumed).
struct JobSize {
  uint64_t faces = 0;
  uint64_t vertices = 0;
  JobKind kind = JobKind::kSegment;
};

// EstimateJobBytes is the estimated peak memory of a Segment job on a mesh
// of `faces` faces (saturating).
uint64_t EstimateJobBytes(uint64_t faces);
// The same for any job (saturating).
uint64_t EstimateJobBytes(const JobSize& size);

// FormatBytes writes a byte count for messages: "484.0 MiB (507510784 bytes)".
std::string FormatBytes(uint64_t bytes);

// ParseByteSize parses "2G", "512M", "1.5G", "4096", "64KiB" (K, M, G, T are
// powers of 1024; an optional trailing "B" or "iB"; case-insensitive).
// nullopt for anything else or for an overflow.
std::optional<uint64_t> ParseByteSize(std::string_view text);

// CgroupMemoryLimit reads the memory limit of this process's cgroup: v2
// (memory.max of the cgroup named in /proc/self/cgroup, else of the
// cgroup root) or v1 (memory/memory.limit_in_bytes). nullopt when there is
// none ("max", or the v1 "unlimited" value) or it cannot be read. `root` is
// the cgroup mount point; tests pass a fake tree.
std::optional<uint64_t> CgroupMemoryLimit(
    const std::string& root = "/sys/fs/cgroup",
    const std::string& proc_self_cgroup = "/proc/self/cgroup");

// PhysicalMemory reads MemTotal from `meminfo` (/proc/meminfo's format,
// "MemTotal:  16314676 kB"); nullopt when it cannot be read. Tests pass a
// file of their own.
std::optional<uint64_t> PhysicalMemory(const std::string& meminfo = "/proc/meminfo");

// DefaultMemoryBudget is what blendseg-server uses without --max-memory:
// 80% of the cgroup limit (the rest is for the idle process, ~19 MB, the
// request messages gRPC holds, and allocator slack), or, without a limit
// (a bare machine, a container without one), half of the physical memory:
// the server shares the machine with others, and one runaway job must not
// take it all. The cgroup limit counts only up to the physical memory.
// 0 (no guard) when neither is known.
uint64_t DefaultMemoryBudget(std::optional<uint64_t> cgroup_limit,
                             std::optional<uint64_t> physical_memory = std::nullopt);

class MemoryGuard {
 public:
  // A Reservation holds part of the budget until it is destroyed or
  // released. Move-only; the guard must outlive it.
  class Reservation {
   public:
    Reservation() = default;
    Reservation(Reservation&& other) noexcept;
    Reservation& operator=(Reservation&& other) noexcept;
    Reservation(const Reservation&) = delete;
    Reservation& operator=(const Reservation&) = delete;
    ~Reservation() { Release(); }

    // Resize changes the reservation to the estimate for `size` (or a
    // Segment job of `faces` faces); RESOURCE_EXHAUSTED (and the
    // reservation unchanged) when the growth does not fit.
    // FAILED_PRECONDITION on an empty reservation.
    absl::Status Resize(uint64_t faces) { return Resize(JobSize{faces}); }
    absl::Status Resize(const JobSize& size);
    // Release returns the bytes to the guard (idempotent).
    void Release();

    uint64_t bytes() const { return bytes_; }
    bool held() const { return guard_ != nullptr; }

   private:
    friend class MemoryGuard;
    Reservation(MemoryGuard* guard, uint64_t bytes) : guard_(guard), bytes_(bytes) {}
    MemoryGuard* guard_ = nullptr;
    uint64_t bytes_ = 0;
  };

  // `budget_bytes` 0 = no limit (reservations are still counted, for the
  // metrics).
  explicit MemoryGuard(uint64_t budget_bytes) : budget_(budget_bytes) {}
  MemoryGuard(const MemoryGuard&) = delete;
  MemoryGuard& operator=(const MemoryGuard&) = delete;

  // Reserve reserves the estimate for a job of `faces` faces (0 = not yet
  // known: the base estimate). RESOURCE_EXHAUSTED naming the estimate and
  // the budget when the estimate alone exceeds the budget, or does not fit
  // beside the jobs that hold reservations now.
  absl::StatusOr<Reservation> Reserve(uint64_t faces) { return Reserve(JobSize{faces}); }
  absl::StatusOr<Reservation> Reserve(const JobSize& size);

  uint64_t budget() const { return budget_; }
  uint64_t reserved() const;
  size_t reservations() const;

 private:
  // Grow adds `more` bytes to a reservation of `current` bytes (a new one
  // when `new_reservation`) for a job of `faces` faces, if they fit.
  absl::Status Grow(uint64_t current, uint64_t more, uint64_t faces, bool new_reservation);
  void Give(uint64_t bytes);

  const uint64_t budget_;
  mutable std::mutex mu_;
  uint64_t reserved_ = 0;
  size_t reservations_ = 0;
};

}  // namespace blendseg::server

#endif  // BLENDSEG_SERVER_MEMORY_GUARD_H_
