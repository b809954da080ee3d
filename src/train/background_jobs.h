#pragma once
// Jobs that run beside the training loop on threads of their own, in any order, each handing back a
// future: test_actor = background's noise-free tests, each through its own CPU copy of a run's agent
// (Run::start_background_test), so that a group's step does not wait for its tests (the loop settles
// each one before anything reads its results: the run's next test, its checkpoint, its final files).
#include <condition_variable>
#include <deque>
#include <functional>
#include <future>
#include <mutex>
#include <thread>
#include <vector>

namespace ddpg {

class BackgroundJobs {
 public:
  // threads < 1: none, and post() runs each job at once on the caller's thread.
  explicit BackgroundJobs(int threads);
  // Runs every job already posted, then joins the threads.
  ~BackgroundJobs();
  BackgroundJobs(const BackgroundJobs&) = delete;
  BackgroundJobs& operator=(const BackgroundJobs&) = delete;

  int threads() const { return static_cast<int>(threads_.size()); }
  // Queues a job; its future is ready when it has run and rethrows what it threw.
  std::future<void> post(std::function<void()> job);

 private:
  void serve();

  std::mutex mutex_;
  std::condition_variable posted_;
  std::deque<std::packaged_task<void()>> jobs_;
  bool quit_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace ddpg
