#include "ddpg/train/trainer.h"

#include <atomic>
#include <chrono>
#include <exception>
#include <filesystem>
#include <thread>

#include "ddpg/base/errors.h"
#include "background_jobs.h"
#include "batched_tests.h"
#include "ddpg/train/build_info.h"
#include "loop.h"
#include "worker_pool.h"

namespace ddpg {
namespace {

namespace fs = std::filesystem;

// test_actor: what a group's noise-free tests act through (README's key table).
enum class TestActor { exported, batched, background };

TestActor test_actor_of(const Config& c, const std::string& device) {
  if (c.test_actor == "background") return TestActor::background;
  return tests_act_batched(c, device) ? TestActor::batched : TestActor::exported;
}

// The due tests of a group's runs: the agents do not change meanwhile, and each test touches only its
// own run. Through the group's actor, all together (batched), through each run's exported policy, side
// by side on the group's workers (exported), or as jobs beside the loop (background; a run's end waits
// for its final test). A watched test (`ddpg train --watch`) runs alone, at once. A run's test before
// is settled first: one test of a run at a time, in order.
void run_due_tests(std::vector<std::unique_ptr<Run>>& runs, const std::vector<int>& active, Agents& agents,
                   const TrainObserver& observer, WorkerPool& pool, TestActor how, BackgroundJobs& jobs) {
  std::vector<Run*> due;
  std::vector<int> due_runs;
  for (int k : active) {
    Run& run = *runs[static_cast<std::size_t>(k)];
    if (!run.test_due()) continue;
    run.settle_test(/*wait=*/true);
    if (how == TestActor::background && !observer.watch_test_episode)
      run.start_background_test(agents, jobs);
    else
      due.push_back(&run), due_runs.push_back(k);
  }
  if (due.empty()) return;
  if (how == TestActor::batched && !observer.watch_test_episode) return run_tests_together(due, agents, observer, pool);
  for (Run* run : due) run->export_test_policy(agents);
  if (observer.watch_test_episode) {
    for (Run* run : due) run->run_test(observer);
    return;
  }
  pool.for_each(due_runs, [&](int k) { runs[static_cast<std::size_t>(k)]->run_test(observer); });
}

// Workers for a group's per-run work (its env steps, minibatch draws and tests): the run's own `threads`
// on the CPU; on a GPU the host's cores, which are otherwise idle there (a group's serial tests took most
// of its time on an H100 host, BENCHMARKS.md), or its share of them when the process trains several
// groups at once. No more workers than runs: the others would only wake.
int group_workers(const Config& c, const torch::Device& device, std::size_t runs, int host_cores) {
  const int all = host_cores > 0 ? host_cores : static_cast<int>(std::thread::hardware_concurrency());
  const int cores = device.is_cpu() ? c.threads : std::max(1, all);
  return std::max(1, std::min(cores, static_cast<int>(runs)));
}

// test_actor = background: threads for the tests beside the workers, the host's cores the workers
// leave (on the CPU, one), no more than the runs and at least one.
int background_threads(const torch::Device& device, std::size_t runs, int workers, int host_cores) {
  if (device.is_cpu()) return 1;
  const int all = host_cores > 0 ? host_cores : static_cast<int>(std::thread::hardware_concurrency());
  return std::max(1, std::min(all - workers, static_cast<int>(runs)));
}

// Algorithm 1 for every run of a group at once: each step, the runs act (their agents' mu together),
// step their own envs (side by side, each on its own worker), store, and the agents that are past their
// warm-up update together. Runs marked `done` (finished with their final files) are left alone.
class GroupLoop {
 public:
  GroupLoop(std::vector<std::unique_ptr<Run>>& runs, Agents& agents, const std::string& device,
            const TrainOptions& options)
      : runs_(runs),
        agents_(agents),
        device_(device),
        options_(options),
        workers_(runs.empty() ? 1
                              : group_workers(runs.front()->config(), torch::Device(device), runs.size(),
                                              options.host_cores)),
        test_actor_(runs.empty() ? TestActor::exported : test_actor_of(runs.front()->config(), device)),
        pool_(workers_),
        tests_(test_actor_ != TestActor::background
                   ? 0
                   : background_threads(torch::Device(device), runs.size(), workers_, options.host_cores)),
        results_(runs.size()),
        stepped_(runs.size()) {}

  std::vector<TrainResult> run(const std::vector<bool>& done);

 private:
  Run& run_of(int k) { return *runs_[static_cast<std::size_t>(k)]; }
  void finish(int k);
  void act();
  void step_envs();
  void update();
  void end_steps();
  void end_episodes();
  void regroup_tail();
  bool stopped();
  // The seconds since `t`, added to `into` (after the device finished, when the times ask for that).
  void time(double LoopTimes::*into, std::chrono::steady_clock::time_point& t);

  std::vector<std::unique_ptr<Run>>& runs_;
  Agents& agents_;
  const std::string device_;
  const TrainOptions& options_;
  const int workers_;
  const TestActor test_actor_;
  WorkerPool pool_;
  FilesWriter writer_;   // the runs' checkpoints, best and final files, off the loop's path
  BackgroundJobs tests_;  // test_actor = background: the tests playing beside the loop (joined first)
  std::vector<TrainResult> results_;
  std::vector<StepResult> stepped_;
  std::vector<int> active_, acting_, updating_;
  std::vector<const float*> s_;
  std::vector<float*> mu_;
  std::vector<Rng*> sampling_;
  std::vector<bool> actor_updating_;
};

void GroupLoop::time(double LoopTimes::*into, std::chrono::steady_clock::time_point& t) {
  if (!options_.times) return;
  if (options_.times->synchronize) synchronize_device(torch::Device(device_));
  const auto now = std::chrono::steady_clock::now();
  options_.times->*into += std::chrono::duration<double>(now - t).count();
  t = now;
}

void GroupLoop::finish(int k) {
  results_[static_cast<std::size_t>(k)] = run_of(k).finish(agents_, device_);
  if (options_.observer.on_run_finished) options_.observer.on_run_finished(k, results_[static_cast<std::size_t>(k)]);
}

// Select a_t = mu(s_t) + eps_k N_t: mu of every run past its warm-up, together.
void GroupLoop::act() {
  acting_.clear(), s_.clear(), mu_.clear();
  for (int k : active_) {
    Run& run = run_of(k);
    run.begin_episode_if_needed();
    if (run.warming_up()) continue;
    acting_.push_back(k);
    s_.push_back(run.observation());
    mu_.push_back(run.mu());
  }
  if (!acting_.empty()) agents_.act(acting_, s_, mu_);
}

// Execute a_t, observe r_t and s_{t+1}, store the transition: each run in its own env, side by side.
void GroupLoop::step_envs() {
  pool_.for_each(active_, [this](int k) { stepped_[static_cast<std::size_t>(k)] = run_of(k).step(agents_.replay(k)); });
  if (options_.times) options_.times->env_steps += static_cast<long long>(active_.size());
}

// Sample a minibatch for each run that updates now; update critics, actors and targets.
void GroupLoop::update() {
  updating_.clear(), sampling_.clear(), actor_updating_.clear();
  for (int k : active_) {
    Run& run = run_of(k);
    if (!run.updates_now(agents_.replay(k))) continue;
    updating_.push_back(k);
    sampling_.push_back(&run.sampling_rng());
    actor_updating_.push_back(run.actor_updates_now());
  }
  if (!updating_.empty()) agents_.update(updating_, sampling_, actor_updating_, pool_);
}

void GroupLoop::end_steps() {
  for (int k : active_) run_of(k).after_step(stepped_[static_cast<std::size_t>(k)], agents_);
}

// Checkpoint where an episode's end asks for it, and finish the runs that are done.
void GroupLoop::end_episodes() {
  std::vector<int> still;
  for (int k : active_) {
    Run& run = run_of(k);
    run.end_pending(agents_, options_.observer);
    if (run.complete()) finish(k);
    else still.push_back(k);
  }
  active_.swap(still);
}

// Once half a batched group's runs are done, the rest go on as a group of their own number: the masked
// update computes every agent of the group, finished or not (noise50: 19 of 150 runs held their group
// for 4x the median run's time). Halving, so a group of K regroups at most log2(K) times.
void GroupLoop::regroup_tail() {
  if (active_.empty() || !agents_.regroups() || 2 * static_cast<std::int64_t>(active_.size()) > agents_.group_size())
    return;
  const auto from = static_cast<int>(agents_.group_size());
  agents_.regroup(active_);
  if (options_.observer.on_regroup) options_.observer.on_regroup(static_cast<int>(active_.size()), from);
}

// On a stop signal: a checkpoint of every unfinished run.
bool GroupLoop::stopped() {
  if (!options_.stop_signal || options_.stop_signal->load() == 0) return false;
  for (int k : active_) {
    run_of(k).save_checkpoint(agents_);
    results_[static_cast<std::size_t>(k)] = run_of(k).stopped_result(options_.stop_signal->load());
  }
  return true;
}

std::vector<TrainResult> GroupLoop::run(const std::vector<bool>& done) {
  // The runs write their files through this loop's writer while it lives.
  struct Writing {
    std::vector<std::unique_ptr<Run>>& runs;
    ~Writing() {
      for (auto& r : runs) r->write_with(nullptr);
    }
  } writing{runs_};
  for (auto& r : runs_) r->write_with(&writer_);
  for (std::size_t k = 0; k < runs_.size(); ++k) {
    if (done[k]) continue;
    runs_[k]->start_session();
    // A run that stopped after its last checkpoint but before its final files writes them now.
    if (runs_[k]->complete()) finish(static_cast<int>(k));
    else active_.push_back(static_cast<int>(k));
  }
  auto t = std::chrono::steady_clock::now();
  while (!active_.empty()) {
    act();
    time(&LoopTimes::act, t);
    step_envs();
    time(&LoopTimes::env, t);
    update();
    time(&LoopTimes::update, t);
    end_steps();
    time(&LoopTimes::bookkeeping, t);
    // Test mu without noise where an episode's end asks for it, the runs' tests side by side
    run_due_tests(runs_, active_, agents_, options_.observer, pool_, test_actor_, tests_);
    for (int k : active_) run_of(k).settle_test(/*wait=*/false);  // the background tests that have ended
    time(&LoopTimes::tests, t);
    end_episodes();
    regroup_tail();
    time(&LoopTimes::checkpoints, t);
    if (options_.times) ++options_.times->steps;
    writer_.check();  // a checkpoint that could not be written stops the group, as it would have at once
    if (stopped()) break;
  }
  writer_.flush();
  return results_;
}

}  // namespace

std::vector<TrainResult> run_group(std::vector<std::unique_ptr<Run>>& runs, Agents& agents, const std::string& device,
                                   const std::vector<bool>& done, const TrainOptions& options) {
  return GroupLoop(runs, agents, device, options).run(done);
}

void warn_skipped(const TrainObserver& observer, int run, const CheckpointSearch& found) {
  if (observer.on_warning)
    for (const auto& p : found.problems) observer.on_warning(run, "skipping " + p);
}

namespace {

TrainResult train_one(const Config& config, const std::string& run_dir, bool resuming, const TrainOptions& options) {
  const torch::Device device = resolve_device(config.device);
  auto agents = make_agents({config}, device, /*group=*/false, options.observer);
  std::vector<std::unique_ptr<Run>> runs;
  if (!resuming) {
    runs.push_back(std::make_unique<Run>(0, config, RunDirectory::create(run_dir, config)));
    return run_group(runs, *agents, device.str(), {false}, options).front();
  }
  runs.push_back(std::make_unique<Run>(0, config, RunDirectory::reopen(run_dir)));
  const CheckpointSearch found = find_latest_checkpoint((fs::path(run_dir) / "checkpoints").string());
  warn_skipped(options.observer, 0, found);
  if (!found.latest) throw Error("cannot resume '" + run_dir + "': no valid checkpoint in its checkpoints/");
  runs.front()->load_checkpoint(*found.latest, *agents, device);
  if (options.observer.on_resume) options.observer.on_resume(0, *found.latest);
  // Complete but without summary.json: stopped after the last checkpoint; run_group() then only writes the final files.
  std::error_code ec;
  if (runs.front()->complete() && fs::exists(fs::path(run_dir) / "summary.json", ec)) {
    TrainResult done;
    done.run_dir = run_dir;
    done.already_complete = true;
    return done;
  }
  runs.front()->write_config();
  return run_group(runs, *agents, device.str(), {false}, options).front();
}

}  // namespace

TrainResult train(const Config& config, const std::string& run_dir, const TrainOptions& options) {
  validate(config, "config");
  configure_runtime(config.threads);
  resolve_device(config.device);  // fail before touching the directory
  create_run_directory(run_dir);
  const DirectoryLock lock(run_dir, "run directory");
  return train_one(config, run_dir, false, options);
}

Config load_run_config(const std::string& run_dir) {
  const fs::path dir(run_dir);
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw UsageError("--resume: '" + run_dir + "' is not a directory");
  if (!fs::exists(dir / "config.toml", ec) || !fs::is_directory(dir / "checkpoints", ec))
    throw UsageError("--resume: '" + run_dir + "' is not a run directory (no config.toml and checkpoints/)");
  return load_config_file((dir / "config.toml").string());
}

TrainResult resume(const std::string& run_dir, const Config& config, const TrainOptions& options) {
  validate(config, "config");
  const Config original = load_run_config(run_dir);
  const DirectoryLock lock(run_dir, "run directory");
  refuse_changes(original, config, "'" + run_dir + "'");
  configure_runtime(config.threads);
  return train_one(config, run_dir, true, options);
}

}  // namespace ddpg
