// write_watchdog.h: finds the streaming calls whose write has waited too
// long for the client to take it (a client that stopped reading keeps the
// HTTP/2 window full), so that they can be cancelled and free what they
// hold. One thread per watchdog, owned by the service; no global state.
#ifndef BLENDSEG_SERVER_WRITE_WATCHDOG_H_
#define BLENDSEG_SERVER_WRITE_WATCHDOG_H_

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <thread>

namespace blendseg::server {

class WriteWatchdog {
 public:
  using Clock = std::chrono::steady_clock;

  // `limit` is how long a write may be in flight; 0 = no limit (no thread,
  // Watch does nothing). The thread looks every `period` (at most a tenth
  // of `limit`, so a stall is found within limit + limit/10).
  explicit WriteWatchdog(std::chrono::milliseconds limit,
                         std::chrono::milliseconds period = std::chrono::milliseconds(200));
  ~WriteWatchdog();  // Stop()
  WriteWatchdog(const WriteWatchdog&) = delete;
  WriteWatchdog& operator=(const WriteWatchdog&) = delete;

  // Watch records that a write starts now and returns its id (0 when the
  // watchdog is off or stopped). Once the write has been in flight for
  // `limit`, `on_stall` runs once, on the watchdog's thread, without any
  // lock of the watchdog held; Unwatch(id) before then means it never runs.
  uint64_t Watch(std::function<void()> on_stall);
  // Unwatch forgets a write (idempotent; 0 is ignored). It does not wait
  // for an `on_stall` that is running.
  void Unwatch(uint64_t id);

  // Stop ends the thread (within one `on_stall` call); writes watched then
  // are forgotten. Idempotent.
  void Stop();

  std::chrono::milliseconds limit() const { return limit_; }

 private:
  struct Entry {
    Clock::time_point started;
    std::function<void()> on_stall;
  };
  void Run();

  const std::chrono::milliseconds limit_;
  const std::chrono::milliseconds period_;
  std::mutex mu_;
  std::condition_variable wake_;
  bool stopping_ = false;
  uint64_t next_id_ = 1;
  std::map<uint64_t, Entry> writes_;  // by id, so oldest first
  std::thread thread_;
};

}  // namespace blendseg::server

#endif  // BLENDSEG_SERVER_WRITE_WATCHDOG_H_
