#include "batched_tests.h"

#include <condition_variable>
#include <cstdint>
#include <exception>
#include <mutex>
#include <thread>

#include <torch/types.h>

namespace ddpg {
namespace {

// Where the runs' test threads meet: each hands in its observation and waits; once every run still
// testing has, the last to arrive acts for all of them and wakes the others. A run whose test is over
// leaves, so that the others do not wait for it.
class Rendezvous {
 public:
  Rendezvous(Agents& agents, int runs) : agents_(agents), live_(runs) {}

  void act(int k, const float* s, float* mu) {
    std::unique_lock<std::mutex> lock(mutex_);
    who_.push_back(k), s_.push_back(s), mu_.push_back(mu);
    const std::uint64_t mine = generation_;
    if (static_cast<int>(who_.size()) == live_) act_for_all();
    else acted_.wait(lock, [&] { return generation_ != mine; });
    if (failed_) std::rethrow_exception(failed_);
  }

  void leave() {
    std::lock_guard<std::mutex> lock(mutex_);
    --live_;
    if (live_ > 0 && static_cast<int>(who_.size()) == live_) act_for_all();
  }

 private:
  void act_for_all() {  // with the lock held
    try {
      if (!failed_) agents_.act(who_, s_, mu_);
    } catch (...) {
      failed_ = std::current_exception();
    }
    who_.clear(), s_.clear(), mu_.clear();
    ++generation_;
    acted_.notify_all();
  }

  Agents& agents_;
  int live_;
  std::mutex mutex_;
  std::condition_variable acted_;
  std::uint64_t generation_ = 0;
  std::vector<int> who_;
  std::vector<const float*> s_;
  std::vector<float*> mu_;
  std::exception_ptr failed_;
};

}  // namespace

bool tests_act_batched(const Config& config, const std::string& device) {
  return config.test_actor == "batched" || (config.test_actor == "auto" && torch::Device(device).is_cuda());
}

// One thread a run, each always started: not run_due_tests' queue of up to `workers` threads, which stops
// taking tests after a failure, since a run that never arrived would hold the others at the rendezvous.
void run_tests_together(const std::vector<Run*>& due, Agents& agents, const TrainObserver& observer) {
  Rendezvous meet(agents, static_cast<int>(due.size()));
  std::vector<std::exception_ptr> failed(due.size());
  std::vector<std::thread> threads;
  for (std::size_t i = 0; i < due.size(); ++i)
    threads.emplace_back([&, i] {
      Run& run = *due[i];
      try {
        run.run_test(observer, [&](const float* s, float* mu) { meet.act(run.index(), s, mu); });
      } catch (...) {
        failed[i] = std::current_exception();
      }
      meet.leave();
    });
  for (auto& t : threads) t.join();
  for (const auto& e : failed)
    if (e) std::rethrow_exception(e);
}

}  // namespace ddpg
