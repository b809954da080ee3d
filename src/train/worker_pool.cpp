#include "worker_pool.h"

namespace ddpg {

WorkerPool::WorkerPool(int size) : size_(size < 1 ? 1 : size) {
  for (int w = 1; w < size_; ++w) threads_.emplace_back([this, w] { serve(w); });
}

WorkerPool::~WorkerPool() {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    quit_ = true;
  }
  start_.notify_all();
  for (auto& t : threads_) t.join();
}

// This worker's share of the current work: the runs k with k % size == worker.
void WorkerPool::work_of(int worker) {
  try {
    for (int k : *runs_)
      if (k % size_ == worker) (*work_)(k);
  } catch (...) {
    const std::lock_guard<std::mutex> lock(mutex_);
    if (!failed_) failed_ = std::current_exception();
  }
}

void WorkerPool::serve(int worker) {
  std::uint64_t seen = 0;
  for (;;) {
    {
      std::unique_lock<std::mutex> lock(mutex_);
      start_.wait(lock, [&] { return quit_ || generation_ != seen; });
      if (quit_) return;
      seen = generation_;
    }
    work_of(worker);
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      --busy_;
    }
    finished_.notify_one();
  }
}

void WorkerPool::for_each(const std::vector<int>& runs, const std::function<void(int)>& work) {
  if (size_ == 1) {
    for (int k : runs) work(k);
    return;
  }
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    runs_ = &runs;
    work_ = &work;
    failed_ = nullptr;
    busy_ = size_ - 1;
    ++generation_;
  }
  start_.notify_all();
  work_of(0);
  std::exception_ptr failed;
  {
    std::unique_lock<std::mutex> lock(mutex_);
    finished_.wait(lock, [&] { return busy_ == 0; });
    failed = failed_;
  }
  if (failed) std::rethrow_exception(failed);
}

}  // namespace ddpg
