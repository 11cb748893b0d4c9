// job_pool.h: the worker threads that run Segment jobs, so that geometry
// never runs on a gRPC thread, with a bounded FIFO of jobs waiting for a
// worker.
#ifndef BLENDSEG_SERVER_JOB_POOL_H_
#define BLENDSEG_SERVER_JOB_POOL_H_

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <list>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "absl/status/status.h"

namespace blendseg::server {

class JobPool {
 public:
  // Job is one unit of work. `run` is required; the other members may be
  // empty.
  struct Job {
    // Runs the job on a worker thread.
    std::function<void()> run;
    // Called instead of `run` when the job will not run: it was cancelled
    // while it waited (is_cancelled() was true when it reached a worker), or
    // the pool shut down before it started. The status says which
    // (CANCELLED, or UNAVAILABLE "server shut down before the job started").
    // Called on the worker or on the thread that calls Shutdown().
    std::function<void(const absl::Status& why)> drop;
    // Polled when the job reaches a worker; true drops the job unrun.
    std::function<bool()> is_cancelled;
    // Asks a running job to stop: Shutdown() calls it for the jobs running
    // at that moment. Must be thread-safe and return quickly; it may race
    // with the end of `run` (and so be called just after `run` returned).
    std::function<void()> cancel;
  };

  // Starts `workers` threads and allows `max_queue` jobs to wait for a
  // worker. Values below 1 worker / 0 queue are clamped to those.
  JobPool(int workers, int max_queue);
  // Shutdown() if it has not been called.
  ~JobPool();

  JobPool(const JobPool&) = delete;
  JobPool& operator=(const JobPool&) = delete;

  // Submit queues `job` (FIFO). A job is accepted while fewer than
  // workers + max_queue jobs are queued or running, so that at most
  // max_queue jobs ever wait for a worker. Returns RESOURCE_EXHAUSTED at once
  // when that many are ("job queue full: 8 jobs waiting, limit 8"),
  // UNAVAILABLE after Shutdown() began, INVALID_ARGUMENT without job.run.
  // On error the job's callbacks are not called.
  absl::Status Submit(Job job);

  // DropCancelled drops (drop() with CANCELLED) every queued job whose
  // is_cancelled() is true now: a call cancelled while it waits frees its
  // place in the queue, and ends, at once instead of when a worker reaches
  // it. Thread-safe; the drops run on the calling thread.
  void DropCancelled();

  // WaitIdle blocks until no job is queued or running, or until `deadline`.
  // Returns true when the pool became idle.
  bool WaitIdle(std::chrono::steady_clock::time_point deadline);

  // Shutdown refuses further jobs, drops every queued job (drop() with
  // UNAVAILABLE), calls cancel() on every running job, and joins the
  // workers once their jobs have returned. Idempotent; concurrent callers
  // all return after the workers are joined. Must not be called from a job
  // (a worker cannot join itself).
  void Shutdown();

  // Jobs waiting for a worker, and jobs running now.
  size_t queued() const;
  size_t running() const;

  int workers() const { return static_cast<int>(threads_.size()); }
  int max_queue() const { return max_queue_; }

 private:
  struct Entry {
    Job job;
  };

  void WorkerLoop();

  const int max_queue_;
  std::vector<std::thread> threads_;

  mutable std::mutex mu_;
  std::condition_variable work_cv_;  // a job was queued, or stopping
  std::condition_variable idle_cv_;  // a job finished or was dropped
  std::deque<std::shared_ptr<Entry>> queue_;
  std::list<std::shared_ptr<Entry>> running_;
  bool stopping_ = false;

  std::once_flag join_once_;
};

}  // namespace blendseg::server

#endif  // BLENDSEG_SERVER_JOB_POOL_H_
