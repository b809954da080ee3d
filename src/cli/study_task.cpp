// `ddpg study run-task DIR I`: what array task I of a study's Slurm job runs (DIR/slurm/study.sbatch):
// its unit of the study's plan, a batched group or one run, resumed from its checkpoints where it has
// them and skipped where it is finished.
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <iostream>

#include <fmt/format.h>

#include "commands.h"
#include "ddpg/base/checkpoint_files.h"
#include "ddpg/base/group_file.h"
#include "ddpg/base/run_files.h"
#include "ddpg/study/study.h"
#include "ddpg/train/group.h"
#include "ddpg/train/trainer.h"

namespace ddpg::cli {
namespace {

namespace fs = std::filesystem;

// One run: resumed from its latest checkpoint, or started afresh (a start that never reached one is removed).
TrainResult train_or_resume(const std::string& run, Config config, TrainOptions& options) {
  std::error_code ec;
  const bool resumable = fs::exists(fs::path(run) / "config.toml", ec) &&
                         find_latest_checkpoint((fs::path(run) / "checkpoints").string()).latest.has_value();
  options.observer.on_episode = [](int, const EpisodeRecord& r) {
    if ((r.episode + 1) % 10 == 0)
      std::cout << fmt::format("episode {}  return {:.2f}\n", r.episode + 1, r.episode_return) << std::flush;
  };
  if (resumable) {
    std::cout << "ddpg: resuming " << run << "\n";
    return resume(run, config, options);
  }
  if (fs::exists(run, ec)) {
    { const DirectoryLock in_use(run, "run directory"); }  // refuses if a process still writes it
    remove_tree(run);
  }
  std::cout << "ddpg: starting " << run << "\n";
  return train(config, run, options);
}

}  // namespace

int run_study_task(const std::string& dir, int index, const std::atomic<int>* stop_signal) {
  const SlurmTask task = read_slurm_task(dir, index);
  // Slurm gives the task its CPUs; LibTorch's threads follow.
  const char* cpus = std::getenv("SLURM_CPUS_PER_TASK");
  const int threads = cpus && std::atoi(cpus) > 0 ? std::atoi(cpus) : 1;
  TrainOptions options;
  options.stop_signal = stop_signal;
  print_resume_messages(options.observer);
  int stopped = 0;
  if (!task.group_file.empty()) {
    std::vector<GroupRun> runs = read_group_file(task.group_file);
    for (auto& r : runs) r.config.threads = threads;
    for (const auto& r : train_group(runs, options)) stopped = std::max(stopped, r.stopped_by_signal);
  } else {
    Config config = load_config_file(task.config);
    config.threads = threads;
    const TrainResult r = train_or_resume(task.run_dir, config, options);
    stopped = r.stopped_by_signal;
    if (!stopped) std::cout << "ddpg: " << task.run_dir << (r.already_complete ? " was finished already\n" : " finished\n");
  }
  if (stopped == SIGUSR1) {
    std::cout << "ddpg: checkpointed at the time-limit warning (SIGUSR1)\n";
    return kCheckpointedForRequeue;
  }
  return stopped ? 128 + stopped : 0;
}

}  // namespace ddpg::cli
