#include "background_jobs.h"

namespace ddpg {

BackgroundJobs::BackgroundJobs(int threads) {
  for (int t = 0; t < threads; ++t) threads_.emplace_back([this] { serve(); });
}

BackgroundJobs::~BackgroundJobs() {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    quit_ = true;
  }
  posted_.notify_all();
  for (auto& t : threads_) t.join();
}

std::future<void> BackgroundJobs::post(std::function<void()> job) {
  std::packaged_task<void()> task(std::move(job));
  auto done = task.get_future();
  if (threads_.empty()) {
    task();
    return done;
  }
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    jobs_.push_back(std::move(task));
  }
  posted_.notify_one();
  return done;
}

void BackgroundJobs::serve() {
  for (;;) {
    std::packaged_task<void()> task;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      posted_.wait(lock, [&] { return quit_ || !jobs_.empty(); });
      if (jobs_.empty()) return;  // quit, and nothing left to run
      task = std::move(jobs_.front());
      jobs_.pop_front();
    }
    task();  // an exception goes into the job's future
  }
}

}  // namespace ddpg
