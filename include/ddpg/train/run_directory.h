#pragma once
// One run directory: what a training run records as it goes, and its final
// files. The files (trainer.h lists them) and their formats live here; the
// trainer only hands over what happened.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "ddpg/train/checkpoint.h"
#include "ddpg/base/config.h"
#include "ddpg/base/run_summary.h"
#include "ddpg/agent/update_stats.h"
#include "ddpg/policy/rollout.h"
#include "ddpg/base/run_files.h"
#include "ddpg/base/tensorboard.h"

namespace ddpg {

class ActionMap;
class AgentState;
struct ProbeStats;
struct PolicyMetadata;

// One training episode: a row of episodes.csv.
struct EpisodeRecord {
  int episode = 0;              // training episode, 0-based
  std::int64_t total_steps = 0;  // env steps so far, warm-up included
  double episode_return = 0;
  int length = 0;
  double eps = 0;
  UpdateStats stats;
  double wall_seconds = 0;  // since the run began, over all its sessions
};

class RunDirectory {
 public:
  // A new run in a directory made by create_run_directory(): config.toml and the CSV headers.
  static RunDirectory create(const std::string& dir, const Config& config);
  // An existing run; its CSVs are reopened when its checkpoint part is loaded.
  static RunDirectory reopen(const std::string& dir);
  // config.toml: every key of the effective config (a resume may change some).
  void write_config(const Config& config);

  void record_episode(const EpisodeRecord& r);
  void record_test_episode(int after_episode, std::int64_t total_steps, int test_episode, const EpisodeResult& r);
  // probe.csv (critic_probe > 0): the critic on the probe transitions after a training episode (probe.h).
  void record_probe(int episode, std::int64_t total_steps, const ProbeStats& stats);
  // The CSVs' lengths; loading it cuts them back to the checkpoint's rows.
  CheckpointPart checkpoint_part();
  // agent.pt, actor.pt (TorchScript, policy.h) and summary.json.
  void finish(const AgentState& agent, const ActionMap& actions, const PolicyMetadata& metadata, const RunSummary& summary);
  // keep_best: agent_best.pt and actor_best.pt, the networks and policy of the best test mean so far.
  void save_best(const AgentState& agent, const ActionMap& actions, const PolicyMetadata& metadata);

  std::string path(const std::string& name) const;
  const std::string& dir() const { return dir_; }

 private:
  explicit RunDirectory(std::string dir) : dir_(std::move(dir)) {}
  std::string dir_;
  CsvWriter episodes_, evals_, probes_;
  bool tensorboard_on_ = false;                   // the config's tensorboard key (write_config)
  std::shared_ptr<EventFileWriter> tensorboard_;  // opened at the session's first record
};

}  // namespace ddpg
