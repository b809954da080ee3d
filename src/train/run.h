#pragma once
// One run of the loop (trainer.cpp): everything of a run but its agent (agents.h): its env and
// test env, action handling, noise, generators, files, and where it stands (Progress), which its
// checkpoints carry (run_checkpoint.cpp).
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <functional>
#include <future>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "agents.h"
#include "background_jobs.h"
#include "ddpg/base/config.h"
#include "files_writer.h"
#include "replay_checkpoint.h"
#include "ddpg/envs/env.h"
#include "ddpg/policy/policy.h"
#include "ddpg/policy/action_map.h"
#include "ddpg/policy/rollout.h"
#include "ddpg/train/exploration.h"
#include "ddpg/train/run_directory.h"
#include "ddpg/train/trainer.h"

namespace ddpg {

using Clock = std::chrono::steady_clock;

// Where a run stands between two env steps: its own part of a checkpoint.
struct Progress {
  int episode = 0;  // episodes ended, so also the index of the one under way; [0, warmup_episodes) are the warm-up
  bool in_episode = false;
  bool env_seeded = false;  // the first reset seeds the training env; later ones continue its stream
  std::int64_t total_steps = 0, warmup_steps = 0;
  double episode_return = 0;
  int episode_length = 0;
  double eps = 0;
  double wall_seconds = 0;  // over all sessions, at the checkpoint
  std::vector<double> final_returns;
  std::vector<float> observation;
  std::string config_toml;  // the run's config: a resume may change only some keys
  // keep_best: the best test mean so far and the training episode after which it came (-1: none yet).
  double best_test_mean = 0;
  int best_after_episode = -1;
  std::int64_t best_total_steps = 0;
};

// A resumed run may change only the keys resume_may_change() allows: a UsageError naming the first other.
void refuse_changes(const Config& original, const Config& now, const std::string& what);

class Run {
 public:
  Run(int index, const Config& config, RunDirectory files);
  int index() const { return index_; }

  const Config& config() const { return config_; }
  const Env& env() const { return *env_; }
  // The budget: total_timesteps env steps (ending mid-episode, as CleanRL's loop), else episodes.
  bool budget_spent() const;
  bool complete() const { return budget_spent() && (config_.total_timesteps > 0 || !p_.in_episode); }
  // Random actions: whole warm-up episodes (the report's), or the first warmup_steps steps (CleanRL's learning_starts).
  bool warming_up() const { return p_.episode < config_.warmup_episodes || p_.total_steps < config_.warmup_steps; }
  int training_episode() const { return p_.episode - config_.warmup_episodes; }
  const float* observation() const { return p_.observation.data(); }
  float* mu() { return mu_.data(); }
  Rng& sampling_rng() { return sampling_rng_; }
  std::int64_t total_steps() const { return p_.total_steps; }
  void write_config() { files_.write_config(config_); }
  void start_session();
  // Where its checkpoints, best and final files are written from their snapshots (the loop's writer);
  // none: at once, on the calling thread.
  void write_with(FilesWriter* writer) { writer_ = writer; }

  // Algorithm 1's steps for this run, in the loop's order: the episode's start, a_t executed and
  // stored, whether the agent updates now, and after the update the step's end.
  void begin_episode_if_needed();
  StepResult step(ReplayBuffer& replay);
  bool updates_now(const ReplayBuffer& replay) const;
  bool actor_updates_now() const { return (p_.total_steps - 1) % config_.policy_frequency == 0; }
  void after_step(const StepResult& r, Agents& agents);

  // An episode's end may call for a test and a checkpoint: the loop runs the due tests of its runs
  // side by side (test_due, export_test_policy, run_test), then end_pending() does the rest in order.
  bool test_due() const { return ending_ && ending_->test; }
  void export_test_policy(Agents& agents);
  // The due test through the exported policy.
  void run_test(const TrainObserver& observer);
  // test_actor = background: the due test as a job on `jobs` while the loop goes on, through a copy of
  // the agent as it is now (the copy and the test env are the job's until it is settled).
  void start_background_test(Agents& agents, BackgroundJobs& jobs);
  // Records a background test that has ended, as run_test records at once: its eval rows (at the step
  // it was due), the final returns, keep_best's policy as it was tested. `wait`: waits for it first.
  // The loop settles a run's test before that run's next test and before its checkpoint or final files.
  void settle_test(bool wait);
  // The due test step by step: run_test's loop (one episode at a time, on the run's test env), and the
  // batched tests' (batched_tests.h), which step many runs' tests side by side, `lanes` episodes of each
  // at once, each lane on a test env of its own. Every test episode starts from its own seed (the same
  // starts every time), so it plays the same on any lane; the episodes are recorded in their order.
  class Test {
   public:
    // `into`: the ended episodes go there (a background test) instead of into the run's records.
    Test(Run& run, const TrainObserver& observer, int lanes = 1, std::vector<EpisodeResult>* into = nullptr);
    bool done() const { return std::none_of(episode_.begin(), episode_.end(), [](const auto& e) { return e.has_value(); }); }
    int lanes() const { return static_cast<int>(episode_.size()); }
    bool playing(int lane) const { return episode_[static_cast<std::size_t>(lane)].has_value(); }
    const float* observation(int lane) const { return episode_[static_cast<std::size_t>(lane)]->observation(); }
    float* mu(int lane) { return mu_[static_cast<std::size_t>(lane)].data(); }  // mu(s), noise-free, actor units
    // One env step of a lane with its mu() through the exported policy's clip and scaling; lanes step
    // side by side (each touches only its own episode). Then, on one thread, settle().
    void step_with_mu(int lane);
    // The lanes whose episodes ended: their results recorded in episode order, the next episodes begun.
    void settle();
    void step_exported();  // lane 0's step with the exported policy's action, settled

   private:
    void begin(int lane);  // the next episode not begun on this lane, or none

    Run& run_;
    const TrainObserver& observer_;
    std::vector<EpisodeResult>* into_;
    int episodes_, begun_ = 0, recorded_ = 0;
    std::vector<RolloutOptions> watch_;          // by lane (an Episode keeps a reference to its own)
    std::vector<std::optional<Episode>> episode_;  // by lane
    std::vector<int> index_;                     // by lane: the test episode it plays
    std::vector<std::vector<float>> mu_, a_;     // by lane
    std::vector<std::optional<EpisodeResult>> ended_;  // by test episode, until recorded
  };
  // The test env of a lane: lane 0's the run's own, the others made at their first test.
  Env& test_env(int lane);
  void end_pending(Agents& agents, const TrainObserver& observer);

  // Checkpoints (run_checkpoint.cpp).
  void save_checkpoint(Agents& agents);
  void load_checkpoint(const std::string& file, Agents& agents, const torch::Device& device);

  // The result of a run stopped by a signal (after its checkpoint), or of a finished one, whose final
  // files finish() writes.
  TrainResult stopped_result(int signal) const;
  TrainResult finish(Agents& agents, const std::string& device);

 private:
  void end_episode(Agents& agents);
  void keep_for_probe(const StepResult& r);
  void record_test_episode(int after_episode, std::int64_t total_steps, int i, const EpisodeResult& e);
  void end_of_steps();
  int final_test_episodes() const;
  // keep_best, after a test due after `after_episode` at `total_steps`; `agent()`: the tested agent.
  void keep_if_best(int after_episode, std::int64_t total_steps,
                    const std::function<std::shared_ptr<const AgentState>()>& agent);
  // Every part of the run's checkpoint; the replay memory's as `replay` says (saving) or from the
  // checkpoint's segments (loading, replay null).
  std::vector<CheckpointPart> checkpoint_parts(Agents& agents, const ReplayCheckpoint::Snapshot* replay);
  ReplayCheckpoint& replay_checkpoint(Agents& agents);
  CheckpointPart probe_part();
  void check_finite(double value, const char* what) const;
  double wall_seconds() const;
  void write(std::function<void()> job);

  int index_;
  Config config_;
  RunDirectory files_;
  std::unique_ptr<Env> env_, test_env_;
  std::vector<std::unique_ptr<Env>> lane_envs_;  // the batched tests' other lanes' test envs
  ActionMap actions_;
  std::unique_ptr<ExplorationNoise> noise_;
  EpsilonSchedule eps_schedule_;
  Rng warmup_rng_, noise_rng_, sampling_rng_;
  Progress p_;
  double wall_before_ = 0;  // wall seconds of earlier sessions of this run
  Clock::time_point t0_ = Clock::now(), session_start_ = Clock::now();
  std::int64_t steps_at_start_ = 0;
  std::string last_checkpoint_, loading_from_;
  // An episode's end (none: the step budget ran out mid-episode) and what follows it.
  struct Ending {
    std::optional<EpisodeRecord> record;
    int after_episode;
    bool test, checkpoint;
    bool background = false;  // its test runs as a job (start_background_test)
  };
  std::optional<Ending> ending_;
  // A test playing as a background job, and what settle_test() records when it has ended.
  struct BackgroundTest {
    int after_episode;
    std::int64_t total_steps;
    std::shared_ptr<const AgentState> agent;  // the tested agent, copied (keep_best's too)
    std::vector<EpisodeResult> results;
    std::unique_ptr<Test> test;
    std::future<void> done;
  };
  std::unique_ptr<BackgroundTest> background_;
  std::optional<Policy> test_policy_;
  FilesWriter* writer_ = nullptr;
  std::unique_ptr<ReplayCheckpoint> replay_checkpoint_;  // made with the first checkpoint saved or loaded
  std::vector<float> s2_, mu_, a_;
  std::vector<double> env_a_, n_;
  std::vector<float> probe_;  // critic_probe: the run's first transitions, as minibatch rows
};

}  // namespace ddpg
