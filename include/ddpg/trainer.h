#pragma once
// `ddpg train`: Algorithm 1's outer loop, with the report's warm-up phase and
// decaying noise weight, writing a run directory:
//   config.toml   the effective config
//   episodes.csv  one row per training episode
//   eval.csv      noise-free test episodes on a separate env instance
//   agent.pt      all four networks
//   actor.pt      the TorchScript policy (see policy.h)
//   summary.json  final test statistics, steps, wall time
//   checkpoints/  everything needed to continue exactly (see checkpoint.h)
#include <atomic>
#include <functional>
#include <string>
#include <vector>

#include "ddpg/config.h"

namespace ddpg {

class DDPG;
class Env;
class ActionMap;

struct TrainResult {
  std::string run_dir;
  long long total_steps = 0;   // env steps, warm-up included
  int episodes = 0;            // training episodes completed
  double final_test_mean = 0;  // mean return of the final test episodes
  double final_test_std = 0;
  double wall_seconds = 0;
  double steps_per_second = 0;  // training phase only
  int stopped_by_signal = 0;    // SIGINT/SIGTERM stopped it after a checkpoint
  bool already_complete = false;  // resume found nothing left to do
};

struct TrainOptions {
  // Live progress: "\r" line on a terminal, else a plain line every
  // `log_every` episodes (0 silences it).
  bool interactive = false;
  int log_every = 10;
  // Set (by a signal handler) to a signal number: finish the current step,
  // write a checkpoint, close the files and return.
  const std::atomic<int>* stop_signal = nullptr;
  // Every K training episodes (and at the end) draw the first test episode
  // into RUN/renders/episode-<k>.gif (needs a build with rendering).
  int render_every = 0;
};

// A new run into an empty or missing directory.
TrainResult train(const Config& config, const std::string& run_dir, const TrainOptions& options);

// Continues a run from its newest valid checkpoint. `config` is the run's own
// (its config.toml) with at most the keys resume_may_change() allows changed;
// anything else is a UsageError naming the key. On CPU the result is bit for
// bit the run that was never interrupted.
TrainResult resume(const std::string& run_dir, const Config& config, const TrainOptions& options);
Config load_run_config(const std::string& run_dir);

struct EpisodeResult {
  double total_reward = 0;
  int length = 0;
  bool reached_terminal = false;
};

// One noise-free episode of the agent's policy from env.reset(seed).
// on_step, if given, sees the env after reset (t = 0, no action) and after
// every step, with the action sent and the return so far.
using StepObserver = std::function<void(const Env& env, const std::vector<double>& action, int t, double total)>;
EpisodeResult run_test_episode(DDPG& agent, const ActionMap& actions, Env& env, std::uint64_t seed,
                               const StepObserver& on_step = nullptr);

// The seed of noise-free test episode i of a run with this seed. Every
// evaluation point uses the same starts, so the test curve compares like with like.
std::uint64_t test_episode_seed(std::uint64_t run_seed, int i);

}  // namespace ddpg
