#pragma once
// `ddpg train`: Algorithm 1's outer loop, with the report's warm-up phase and
// decaying noise weight, writing a run directory (run_directory.h):
//   config.toml   the effective config
//   episodes.csv  one row per training episode
//   eval.csv      noise-free test episodes on a separate env instance
//   agent.pt      all four networks
//   actor.pt      the TorchScript policy (see policy.h)
//   summary.json  final test statistics, steps, wall time
//   checkpoints/  everything needed to continue exactly (see checkpoint.h)
//
// A group of runs (many seeds) trains as one: every run steps its own env in
// turn and one BatchedDDPG (batched_ddpg.h) updates all their agents at once.
// Each run is still the experiment of its own seed, with its own ordinary run
// directory, checkpoints included.
#include <atomic>
#include <functional>
#include <string>
#include <vector>

#include "ddpg/base/config.h"
#include "ddpg/base/group_file.h"
#include "ddpg/policy/rollout.h"
#include "ddpg/train/run_directory.h"

namespace ddpg {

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

// What the command layer watches while runs train; each may be left empty.
struct TrainObserver {
  // After each training episode of run `run` (0 for a single run), its row of episodes.csv.
  std::function<void(int run, const EpisodeRecord&)> on_episode;
  // Before each noise-free test episode: something to watch its steps (a GIF of it), or nothing.
  std::function<StepObserver(int run, int after_episode, int test_episode)> watch_test_episode;
  // After a run of a group wrote its final files.
  std::function<void(int run, const TrainResult&)> on_run_finished;
  // A run resumes from `checkpoint`.
  std::function<void(int run, const std::string& checkpoint)> on_resume;
  // Something the user should know that does not stop the run: a checkpoint skipped as unreadable, and why.
  std::function<void(int run, const std::string& message)> on_warning;
};

// The commands' messages about resuming (src/train/train_messages.cpp): "from <checkpoint>" on stdout and
// "ddpg: warning: ..." on stderr. Sets on_resume and on_warning; `warnings_only` leaves on_resume empty.
void print_resume_messages(TrainObserver& observer, bool warnings_only = false);

struct TrainOptions {
  // Set (by a signal handler) to a signal number: finish the current step,
  // write a checkpoint of every unfinished run, close the files and return.
  const std::atomic<int>* stop_signal = nullptr;
  TrainObserver observer;
};

// A new run into an empty or missing directory.
TrainResult train(const Config& config, const std::string& run_dir, const TrainOptions& options);

// Continues a run from its newest valid checkpoint. `config` is the run's own
// (its config.toml) with at most the keys resume_may_change() allows changed;
// anything else is a UsageError naming the key. On CPU the result is bit for
// bit the run that was never interrupted.
TrainResult resume(const std::string& run_dir, const Config& config, const TrainOptions& options);
Config load_run_config(const std::string& run_dir);

// A group's runs (base/group_file.h): a directory with a valid checkpoint resumes
// from it, a finished one is left alone, any other starts afresh.
// Trains the runs as one batched group on configs[0].device. They must agree
// in everything the update shares (group_key()). Results in the runs' order.
std::vector<TrainResult> train_group(const std::vector<GroupRun>& runs, const TrainOptions& options);
// Refuses a batched group of `runs` runs of `config` (UsageError, one line naming both sides) when
// what it needs exceeds what this machine has: the memory of BatchedDDPG on the group's device
// (BatchedDDPG::device_bytes), the host memory of its `replay_transitions` replay slots in all and
// of each run's envs and buffers, and three open files per run. Called before anything is written.
void check_group_fits(const Config& config, std::int64_t runs, std::int64_t replay_transitions);
// The config keys that runs of one group must share, as one text: the
// networks, the update's hyperparameters but the per-agent ones (actor_lr,
// critic_lr, tau: BatchedDDPG keeps them as [K] tensors), the env (its
// shapes), the device. Noise, budgets and seeds are each run's own anyway.
std::string group_key(const Config& config);

}  // namespace ddpg
