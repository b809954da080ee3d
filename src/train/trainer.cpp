#include "ddpg/train/trainer.h"

#include <atomic>
#include <exception>
#include <filesystem>
#include <thread>

#include "ddpg/base/errors.h"
#include "ddpg/train/build_info.h"
#include "loop.h"

namespace ddpg {
namespace {

namespace fs = std::filesystem;

// The due tests of a group's runs, on up to `workers` threads: the agents do not change meanwhile, and
// each test touches only its own run (a watched test, `ddpg train --watch`, runs alone).
void run_due_tests(std::vector<std::unique_ptr<Run>>& runs, const std::vector<int>& active, Agents& agents,
                   const TrainObserver& observer, int workers) {
  std::vector<Run*> due;
  for (int k : active)
    if (Run& run = *runs[static_cast<std::size_t>(k)]; run.test_due()) {
      run.export_test_policy(agents);
      due.push_back(&run);
    }
  const auto n = static_cast<std::size_t>(observer.watch_test_episode ? 1 : std::max(1, workers));
  if (due.size() <= 1 || n == 1) {
    for (Run* run : due) run->run_test(observer);
    return;
  }
  std::atomic<std::size_t> next{0};
  std::vector<std::exception_ptr> failed(std::min(n, due.size()));
  std::vector<std::thread> threads;
  for (std::size_t t = 0; t < failed.size(); ++t)
    threads.emplace_back([&, t] {
      try {
        for (std::size_t i; (i = next++) < due.size();) due[i]->run_test(observer);
      } catch (...) {
        failed[t] = std::current_exception();
        next = due.size();  // the others stop after their current test
      }
    });
  for (auto& t : threads) t.join();
  for (const auto& e : failed)
    if (e) std::rethrow_exception(e);
}

// Threads for a group's tests: the run's own `threads` on the CPU; on a GPU the host's cores, which
// are otherwise idle there (a group's serial tests took most of its time on an H100 host, BENCHMARKS.md).
int test_threads(const Config& c, const torch::Device& device) {
  if (device.is_cpu()) return c.threads;
  return std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

}  // namespace

// Algorithm 1 for every run of a group at once: each step, the runs act (their
// agents' mu together), step their own envs, store, and the agents that are
// past their warm-up update together.
// Runs marked `done` (finished with their final files) are left alone.
std::vector<TrainResult> run_group(std::vector<std::unique_ptr<Run>>& runs, Agents& agents, const std::string& device,
                                   const std::vector<bool>& done, const TrainOptions& options) {
  std::vector<TrainResult> results(runs.size());
  const int workers = runs.empty() ? 1 : test_threads(runs.front()->config(), torch::Device(device));
  std::vector<int> active, acting, updating;
  auto finish = [&](int k) {
    results[static_cast<std::size_t>(k)] = runs[static_cast<std::size_t>(k)]->finish(agents, device);
    if (options.observer.on_run_finished) options.observer.on_run_finished(k, results[static_cast<std::size_t>(k)]);
  };
  for (std::size_t k = 0; k < runs.size(); ++k) {
    if (done[k]) continue;
    runs[k]->start_session();
    // A run that stopped after its last checkpoint but before its final files writes them now.
    if (runs[k]->complete()) finish(static_cast<int>(k));
    else active.push_back(static_cast<int>(k));
  }
  std::vector<const float*> s;
  std::vector<float*> mu;
  std::vector<Rng*> sampling;
  std::vector<StepResult> stepped(runs.size());
  std::vector<bool> actor_updating;
  while (!active.empty()) {
    // Select a_t = mu(s_t) + eps_k N_t: mu of every run past its warm-up, together
    acting.clear(), s.clear(), mu.clear();
    for (int k : active) {
      Run& run = *runs[static_cast<std::size_t>(k)];
      run.begin_episode_if_needed();
      if (run.warming_up()) continue;
      acting.push_back(k);
      s.push_back(run.observation());
      mu.push_back(run.mu());
    }
    if (!acting.empty()) agents.act(acting, s, mu);
    // Execute a_t, observe r_t and s_{t+1}, store the transition: each run in its own env
    updating.clear(), sampling.clear(), actor_updating.clear();
    for (int k : active) {
      Run& run = *runs[static_cast<std::size_t>(k)];
      stepped[static_cast<std::size_t>(k)] = run.step(agents.replay(k));
      if (run.updates_now(agents.replay(k))) {
        updating.push_back(k);
        sampling.push_back(&run.sampling_rng());
        actor_updating.push_back(run.actor_updates_now());
      }
    }
    // Sample a minibatch for each; update critics, actors and targets
    if (!updating.empty()) agents.update(updating, sampling, actor_updating);
    for (int k : active) runs[static_cast<std::size_t>(k)]->after_step(stepped[static_cast<std::size_t>(k)], agents);
    // Test mu without noise where an episode's end asks for it; then checkpoint, and finish the runs done
    run_due_tests(runs, active, agents, options.observer, workers);
    std::vector<int> still;
    for (int k : active) {
      Run& run = *runs[static_cast<std::size_t>(k)];
      run.end_pending(agents, options.observer);
      if (run.complete()) finish(k);
      else still.push_back(k);
    }
    active.swap(still);

    if (options.stop_signal && options.stop_signal->load() != 0) {
      for (int k : active) {
        runs[static_cast<std::size_t>(k)]->save_checkpoint(agents);
        results[static_cast<std::size_t>(k)] = runs[static_cast<std::size_t>(k)]->stopped_result(options.stop_signal->load());
      }
      break;
    }
  }
  return results;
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
