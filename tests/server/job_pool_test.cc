// Tests of server/job_pool: admission, FIFO order, dropping and shutdown.
// Jobs block on Notifications, so every outcome is deterministic.
#include "server/job_pool.h"

#include <atomic>
#include <chrono>
#include <memory>
#include <mutex>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "server/test_support.h"
#include "testing/status_matchers.h"

namespace blendseg::server {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::kWaitLimit;
using ::blendseg::testing::Notification;
using ::blendseg::testing::StatusIs;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

// BlockingJob makes a job that signals `started` and then waits for
// `release` (bounded).
JobPool::Job BlockingJob(Notification* started, const Notification* release) {
  JobPool::Job job;
  job.run = [started, release] {
    started->Notify();
    release->WaitFor();
  };
  return job;
}

std::chrono::steady_clock::time_point Later() {
  return std::chrono::steady_clock::now() + kWaitLimit;
}

TEST(JobPoolTest, FullQueueIsRefusedWithResourceExhaustedAtOnce) {
  JobPool pool(/*workers=*/1, /*max_queue=*/2);
  Notification started, release;
  ASSERT_THAT(pool.Submit(BlockingJob(&started, &release)), IsOk());
  ASSERT_TRUE(started.WaitFor());
  std::atomic<int> ran{0};
  for (int i = 0; i < 2; ++i) {
    JobPool::Job job;
    job.run = [&ran] { ++ran; };
    ASSERT_THAT(pool.Submit(std::move(job)), IsOk());
  }
  EXPECT_EQ(pool.queued(), 2u);

  JobPool::Job refused;
  bool refused_called = false;
  refused.run = [&refused_called] { refused_called = true; };
  refused.drop = [&refused_called](const absl::Status&) { refused_called = true; };
  EXPECT_THAT(pool.Submit(std::move(refused)),
              StatusIs(absl::StatusCode::kResourceExhausted,
                       HasSubstr("job queue full: 2 jobs waiting, limit 2")));

  release.Notify();
  ASSERT_TRUE(pool.WaitIdle(Later()));
  EXPECT_EQ(ran.load(), 2);
  EXPECT_FALSE(refused_called);
}

TEST(JobPoolTest, AcceptanceDoesNotDependOnWorkersHavingPickedUpJobs) {
  // Two workers and no queue: exactly two jobs are accepted, however fast
  // the workers wake up.
  JobPool pool(/*workers=*/2, /*max_queue=*/0);
  Notification started_a, started_b, release;
  ASSERT_THAT(pool.Submit(BlockingJob(&started_a, &release)), IsOk());
  ASSERT_THAT(pool.Submit(BlockingJob(&started_b, &release)), IsOk());
  JobPool::Job third;
  third.run = [] {};
  EXPECT_THAT(pool.Submit(std::move(third)),
              StatusIs(absl::StatusCode::kResourceExhausted,
                       HasSubstr("job queue full: 0 jobs waiting, limit 0")));
  ASSERT_TRUE(started_a.WaitFor());
  ASSERT_TRUE(started_b.WaitFor());
  EXPECT_EQ(pool.running(), 2u);
  release.Notify();
  ASSERT_TRUE(pool.WaitIdle(Later()));
}

TEST(JobPoolTest, RunsQueuedJobsInSubmissionOrder) {
  JobPool pool(/*workers=*/1, /*max_queue=*/8);
  Notification started, release;
  ASSERT_THAT(pool.Submit(BlockingJob(&started, &release)), IsOk());
  ASSERT_TRUE(started.WaitFor());
  std::mutex mu;
  std::vector<int> order;
  for (int i = 0; i < 6; ++i) {
    JobPool::Job job;
    job.run = [&mu, &order, i] {
      std::lock_guard<std::mutex> lock(mu);
      order.push_back(i);
    };
    ASSERT_THAT(pool.Submit(std::move(job)), IsOk());
  }
  release.Notify();
  ASSERT_TRUE(pool.WaitIdle(Later()));
  EXPECT_THAT(order, ElementsAre(0, 1, 2, 3, 4, 5));
}

// QueuedPair makes two jobs to queue behind a held worker, recording what
// becomes of them: one that `cancelled` cancels, then a plain one.
struct QueuedPair {
  std::atomic<bool> cancelled{false};
  bool ran = false, plain_ran = false;
  absl::Status dropped_with = absl::OkStatus();

  JobPool::Job Cancellable() {
    JobPool::Job job;
    job.run = [this] { ran = true; };
    job.drop = [this](const absl::Status& why) { dropped_with = why; };
    job.is_cancelled = [this] { return cancelled.load(); };
    return job;
  }
  JobPool::Job Plain() {
    JobPool::Job job;
    job.run = [this] { plain_ran = true; };
    job.is_cancelled = [] { return false; };
    return job;
  }
};

TEST(JobPoolTest, JobCancelledWhileQueuedIsDroppedWithoutRunning) {
  JobPool pool(/*workers=*/1, /*max_queue=*/4);
  Notification started, release;
  ASSERT_THAT(pool.Submit(BlockingJob(&started, &release)), IsOk());
  ASSERT_TRUE(started.WaitFor());

  QueuedPair jobs;
  ASSERT_THAT(pool.Submit(jobs.Cancellable()), IsOk());
  ASSERT_THAT(pool.Submit(jobs.Plain()), IsOk());

  jobs.cancelled = true;
  release.Notify();
  ASSERT_TRUE(pool.WaitIdle(Later()));
  EXPECT_FALSE(jobs.ran);
  EXPECT_THAT(jobs.dropped_with, StatusIs(absl::StatusCode::kCancelled, HasSubstr("queued")));
  EXPECT_TRUE(jobs.plain_ran);
}

TEST(JobPoolTest, DropCancelledEndsCancelledQueuedJobsAtOnceAndKeepsTheOthers) {
  JobPool pool(/*workers=*/1, /*max_queue=*/4);
  Notification started, release;
  ASSERT_THAT(pool.Submit(BlockingJob(&started, &release)), IsOk());
  ASSERT_TRUE(started.WaitFor());

  QueuedPair jobs;
  ASSERT_THAT(pool.Submit(jobs.Cancellable()), IsOk());
  ASSERT_THAT(pool.Submit(jobs.Plain()), IsOk());

  pool.DropCancelled();  // nothing cancelled yet
  EXPECT_EQ(pool.queued(), 2u);
  jobs.cancelled = true;
  pool.DropCancelled();
  // Dropped while the worker is still held: the queue slot is free now.
  EXPECT_THAT(jobs.dropped_with, StatusIs(absl::StatusCode::kCancelled, HasSubstr("queued")));
  EXPECT_EQ(pool.queued(), 1u);
  release.Notify();
  ASSERT_TRUE(pool.WaitIdle(Later()));
  EXPECT_FALSE(jobs.ran);
  EXPECT_TRUE(jobs.plain_ran);
}

TEST(JobPoolTest, ShutdownDropsQueuedJobsAndCancelsRunningOnes) {
  JobPool pool(/*workers=*/1, /*max_queue=*/4);
  Notification started, cancel_requested;
  std::atomic<bool> running_returned{false};
  JobPool::Job running;
  running.run = [&] {
    started.Notify();
    cancel_requested.WaitFor();
    running_returned = true;
  };
  running.cancel = [&cancel_requested] { cancel_requested.Notify(); };
  ASSERT_THAT(pool.Submit(std::move(running)), IsOk());
  ASSERT_TRUE(started.WaitFor());

  std::vector<absl::Status> dropped;
  std::atomic<int> ran{0};
  for (int i = 0; i < 3; ++i) {
    JobPool::Job queued;
    queued.run = [&ran] { ++ran; };
    queued.drop = [&dropped](const absl::Status& why) { dropped.push_back(why); };
    ASSERT_THAT(pool.Submit(std::move(queued)), IsOk());
  }

  pool.Shutdown();  // returns once the running job has returned
  EXPECT_TRUE(cancel_requested.HasBeenNotified());
  EXPECT_TRUE(running_returned.load());
  EXPECT_EQ(ran.load(), 0);
  ASSERT_EQ(dropped.size(), 3u);
  for (const absl::Status& status : dropped) {
    EXPECT_THAT(status, StatusIs(absl::StatusCode::kUnavailable, HasSubstr("shut down")));
  }
  EXPECT_EQ(pool.queued(), 0u);
  EXPECT_EQ(pool.running(), 0u);
}

TEST(JobPoolTest, SubmitAfterShutdownIsUnavailable) {
  JobPool pool(/*workers=*/2, /*max_queue=*/2);
  pool.Shutdown();
  pool.Shutdown();  // idempotent
  JobPool::Job job;
  job.run = [] {};
  EXPECT_THAT(pool.Submit(std::move(job)),
              StatusIs(absl::StatusCode::kUnavailable, HasSubstr("shut down")));
}

TEST(JobPoolTest, SubmitWithoutRunFunctionIsInvalidArgument) {
  JobPool pool(/*workers=*/1, /*max_queue=*/1);
  EXPECT_THAT(pool.Submit(JobPool::Job{}),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("no run function")));
}

TEST(JobPoolTest, WaitIdleTimesOutWhileAJobRunsAndSucceedsAfterwards) {
  JobPool pool(/*workers=*/1, /*max_queue=*/0);
  Notification started, release;
  ASSERT_THAT(pool.Submit(BlockingJob(&started, &release)), IsOk());
  ASSERT_TRUE(started.WaitFor());
  EXPECT_FALSE(pool.WaitIdle(std::chrono::steady_clock::now() + std::chrono::milliseconds(20)));
  release.Notify();
  EXPECT_TRUE(pool.WaitIdle(Later()));
}

TEST(JobPoolTest, ClampsNonPositiveSizes) {
  JobPool pool(/*workers=*/0, /*max_queue=*/-3);
  EXPECT_EQ(pool.workers(), 1);
  EXPECT_EQ(pool.max_queue(), 0);
}

}  // namespace
}  // namespace blendseg::server
