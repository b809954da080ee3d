#pragma once
// Worker threads for a group's per-run work (its env steps, its minibatch draws): run k's work always
// goes to worker k % size, so that one thread owns each env, and since every run's work touches only
// that run, the results do not depend on the number of workers.
#include <condition_variable>
#include <cstddef>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace ddpg {

class WorkerPool {
 public:
  // size <= 1: everything on the calling thread. The caller is worker 0 and size - 1 threads the others.
  explicit WorkerPool(int size);
  ~WorkerPool();
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  int size() const { return size_; }
  // work(k) for every k in `runs`, k on worker k % size; returns when all are done, rethrowing the
  // first exception one of them threw.
  void for_each(const std::vector<int>& runs, const std::function<void(int)>& work);

 private:
  void serve(int worker);
  void work_of(int worker);

  int size_;
  std::vector<std::thread> threads_;
  std::mutex mutex_;
  std::condition_variable start_, finished_;
  std::uint64_t generation_ = 0;  // one more for each for_each
  int busy_ = 0;                  // workers still on the current generation
  bool quit_ = false;
  const std::vector<int>* runs_ = nullptr;
  const std::function<void(int)>* work_ = nullptr;
  std::exception_ptr failed_;
};

}  // namespace ddpg
