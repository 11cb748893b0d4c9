#include "server/write_watchdog.h"

#include <algorithm>
#include <utility>
#include <vector>

namespace blendseg::server {

WriteWatchdog::WriteWatchdog(std::chrono::milliseconds limit, std::chrono::milliseconds period)
    : limit_(std::max(limit, std::chrono::milliseconds(0))),
      period_(std::max(std::chrono::milliseconds(1), std::min(period, limit_ / 10))) {
  if (limit_.count() > 0) thread_ = std::thread([this] { Run(); });
}

WriteWatchdog::~WriteWatchdog() { Stop(); }

uint64_t WriteWatchdog::Watch(std::function<void()> on_stall) {
  std::lock_guard<std::mutex> lock(mu_);
  if (limit_.count() == 0 || stopping_) return 0;
  const uint64_t id = next_id_++;
  writes_.emplace(id, Entry{Clock::now(), std::move(on_stall)});
  return id;
}

void WriteWatchdog::Unwatch(uint64_t id) {
  if (id == 0) return;
  std::lock_guard<std::mutex> lock(mu_);
  writes_.erase(id);
}

void WriteWatchdog::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
    writes_.clear();
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void WriteWatchdog::Run() {
  std::unique_lock<std::mutex> lock(mu_);
  while (!stopping_) {
    wake_.wait_for(lock, period_, [this] { return stopping_; });
    if (stopping_) break;
    // Ids grow with the start time, so the stalled writes come first.
    const Clock::time_point cutoff = Clock::now() - limit_;
    std::vector<std::function<void()>> stalled;
    for (auto it = writes_.begin(); it != writes_.end() && it->second.started <= cutoff;) {
      stalled.push_back(std::move(it->second.on_stall));
      it = writes_.erase(it);
    }
    if (stalled.empty()) continue;
    lock.unlock();
    for (std::function<void()>& on_stall : stalled) on_stall();
    lock.lock();
  }
}

}  // namespace blendseg::server
