#pragma once
// summary.json: what a finished run writes last (its final test returns, steps, wall time, where it
// trained), and what a study reads of it. Its presence marks a run as finished.
#include <cstdint>
#include <string>
#include <vector>

namespace ddpg {

struct RunSummary {
  std::string env, noise;
  std::uint64_t seed = 0;
  int episodes = 0;
  std::int64_t total_steps = 0;
  std::vector<double> final_test_returns;
  double final_test_mean = 0, final_test_std = 0;
  double wall_seconds = 0, train_steps_per_second = 0;
  std::string device;
  int threads = 1;
  // The BLAS build and the kernel it chose for this CPU (OpenBLAS's config string). OpenBLAS picks its
  // kernels per CPU model, and another kernel rounds the products differently: the same seed then trains
  // another run (README, "Determinism"). Empty in runs written before it was recorded.
  std::string blas{};
  // keep_best: the best noise-free test mean and the training episode (0-based) after which it came; -1: not kept.
  double best_test_mean = 0;
  int best_after_episode = -1;
  std::int64_t best_total_steps = 0;
};

// A finished run's summary.json; Error naming the file when it is missing or unreadable.
RunSummary read_run_summary(const std::string& run_dir);
// Writes run_dir/summary.json whole or not at all.
void write_run_summary(const std::string& run_dir, const RunSummary& summary);

}  // namespace ddpg
