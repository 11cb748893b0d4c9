#include "server/job_pool.h"

#include <algorithm>
#include <iterator>
#include <utility>

#include "absl/strings/str_cat.h"

namespace blendseg::server {

JobPool::JobPool(int workers, int max_queue) : max_queue_(std::max(0, max_queue)) {
  const int count = std::max(1, workers);
  threads_.reserve(static_cast<size_t>(count));
  for (int i = 0; i < count; ++i) threads_.emplace_back([this] { WorkerLoop(); });
}

JobPool::~JobPool() { Shutdown(); }

absl::Status JobPool::Submit(Job job) {
  if (!job.run) return absl::InvalidArgumentError("job has no run function");
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_) return absl::UnavailableError("job pool is shut down");
    const size_t workers = threads_.size();
    const size_t accepted = queue_.size() + running_.size();
    if (accepted >= workers + static_cast<size_t>(max_queue_)) {
      return absl::ResourceExhaustedError(absl::StrCat("job queue full: ", accepted - workers,
                                                       " jobs waiting, limit ", max_queue_));
    }
    auto entry = std::make_shared<Entry>();
    entry->job = std::move(job);
    queue_.push_back(std::move(entry));
  }
  work_cv_.notify_one();
  return absl::OkStatus();
}

void JobPool::WorkerLoop() {
  for (;;) {
    std::shared_ptr<Entry> entry;
    std::list<std::shared_ptr<Entry>>::iterator slot;
    {
      std::unique_lock<std::mutex> lock(mu_);
      work_cv_.wait(lock, [this] { return stopping_ || !queue_.empty(); });
      // Shutdown() empties the queue when it sets stopping_, so an empty
      // queue here means the pool is stopping.
      if (queue_.empty()) return;
      entry = std::move(queue_.front());
      queue_.pop_front();
      running_.push_back(entry);
      slot = std::prev(running_.end());
    }
    Job& job = entry->job;
    if (job.is_cancelled && job.is_cancelled()) {
      if (job.drop) job.drop(absl::CancelledError("the call was cancelled while its job was queued"));
    } else {
      job.run();
    }
    {
      std::lock_guard<std::mutex> lock(mu_);
      running_.erase(slot);
    }
    idle_cv_.notify_all();
  }
}

void JobPool::DropCancelled() {
  std::vector<std::shared_ptr<Entry>> dropped;
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (auto it = queue_.begin(); it != queue_.end();) {
      const Job& job = (*it)->job;
      if (job.is_cancelled && job.is_cancelled()) {
        dropped.push_back(std::move(*it));
        it = queue_.erase(it);
      } else {
        ++it;
      }
    }
  }
  if (dropped.empty()) return;
  for (const std::shared_ptr<Entry>& entry : dropped) {
    if (entry->job.drop) {
      entry->job.drop(absl::CancelledError("the call was cancelled while its job was queued"));
    }
  }
  idle_cv_.notify_all();
}

bool JobPool::WaitIdle(std::chrono::steady_clock::time_point deadline) {
  std::unique_lock<std::mutex> lock(mu_);
  return idle_cv_.wait_until(lock, deadline,
                             [this] { return queue_.empty() && running_.empty(); });
}

void JobPool::Shutdown() {
  std::call_once(join_once_, [this] {
    std::deque<std::shared_ptr<Entry>> dropped;
    std::vector<std::shared_ptr<Entry>> running;
    {
      std::lock_guard<std::mutex> lock(mu_);
      stopping_ = true;
      dropped.swap(queue_);
      running.assign(running_.begin(), running_.end());
    }
    work_cv_.notify_all();
    for (const std::shared_ptr<Entry>& entry : dropped) {
      if (entry->job.drop) {
        entry->job.drop(absl::UnavailableError("server shut down before the job started"));
      }
    }
    idle_cv_.notify_all();
    for (const std::shared_ptr<Entry>& entry : running) {
      if (entry->job.cancel) entry->job.cancel();
    }
    for (std::thread& thread : threads_) thread.join();
  });
}

size_t JobPool::queued() const {
  std::lock_guard<std::mutex> lock(mu_);
  return queue_.size();
}

size_t JobPool::running() const {
  std::lock_guard<std::mutex> lock(mu_);
  return running_.size();
}

}  // namespace blendseg::server
