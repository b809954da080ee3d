#include "ddpg/train/group.h"

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <map>
#include <numeric>
#include <mutex>
#include <thread>

#include <fmt/format.h>

#include "ddpg/agent/batched_ddpg.h"
#include "ddpg/agent/cuda_graph.h"
#include "ddpg/base/errors.h"
#include "ddpg/base/run_files.h"
#include "ddpg/envs/registry.h"
#include "ddpg/train/build_info.h"
#include "loop.h"

namespace ddpg {
namespace {

namespace fs = std::filesystem;

// An env's observation and action sizes, as "17 observations, 6 actions" (each env id built once).
std::string shapes_of(const std::string& env) {
  static std::mutex lock;
  static std::map<std::string, std::string> known;
  const std::lock_guard<std::mutex> hold(lock);
  auto it = known.find(env);
  if (it == known.end()) {
    const auto e = make_env(env);
    it = known.emplace(env, fmt::format("{} observations, {} actions", e->observation_size(), e->action_size())).first;
  }
  return it->second;
}

// Seconds one step of `env` takes on this host: a fresh env of its own (the runs' envs and seeds are not
// touched) stepped with the zero action, inside every task's bounds, for 200 steps and at least 5 ms,
// starting a new episode where one ends. Each env id probed once per process.
double env_step_seconds(const std::string& env) {
  static std::mutex lock;
  static std::map<std::string, double> known;
  const std::lock_guard<std::mutex> hold(lock);
  auto it = known.find(env);
  if (it == known.end()) {
    const auto e = make_env(env);
    std::vector<float> observation(e->observation_size());
    const std::vector<double> action(e->action_size(), 0.0);
    e->reset(0, observation.data());
    const auto start = std::chrono::steady_clock::now();
    double elapsed = 0.0;
    int steps = 0;
    while (steps < 200 || elapsed < 0.005) {
      const StepResult r = e->step(action.data(), observation.data());
      if (r.terminated || r.truncated) e->reset(std::nullopt, observation.data());
      ++steps;
      elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    }
    it = known.emplace(env, elapsed / steps).first;
  }
  return it->second;
}

// The group keys (BatchedDDPG::shared_keys, and the env's shapes) in which two configs differ, as
// "key (a vs b), ...".
std::string group_differences(const Config& a, const Config& b) {
  std::string out;
  if (shapes_of(a.env) != shapes_of(b.env))
    out = fmt::format("env ({} vs {}: {} vs {})", a.env, b.env, shapes_of(a.env), shapes_of(b.env));
  for (const auto& k : BatchedDDPG::shared_keys())
    if (value_text(a, k) != value_text(b, k))
      out += fmt::format("{}{} ({} vs {})", out.empty() ? "" : ", ", k, value_text(a, k), value_text(b, k));
  return out;
}

}  // namespace

std::string group_key(const Config& c) {
  std::string key = "shapes=" + shapes_of(c.env) + "\n";
  for (const auto& k : BatchedDDPG::shared_keys()) key += k + "=" + value_text(c, k) + "\n";
  return key;
}

void check_groups_fit(const std::vector<GroupSize>& together) {
  auto gb = [](std::int64_t bytes) { return fmt::format("{:.1f} GB", static_cast<double>(bytes) / 1e9); };
  std::int64_t on_host = 0, runs = 0;
  std::map<std::string, std::int64_t> on_device;  // by device, the CUDA ones
  std::string what, what_on_host;
  for (const GroupSize& g : together) {
    const Config& c = g.config;
    const torch::Device device = resolve_device(c.device);
    const auto env = make_env(c.env);
    const auto obs = static_cast<std::int64_t>(env->observation_size()), act = static_cast<std::int64_t>(env->action_size());
    const std::int64_t bytes = BatchedDDPG::device_bytes(c, obs, act, g.runs);
    // The replay rows (s, a, r, s', terminal as float32), the pinned minibatches, and per run its
    // envs, noise, CSV writers and bookkeeping: 64 KB, measured as a few KB and kept generous.
    const std::int64_t row = (2 * obs + act + 2) * 4;
    on_host += g.replay_transitions * row + g.runs * (c.batch_size * row + 64 * 1024);
    if (device.is_cpu()) on_host += bytes;
    else on_device[device.has_index() ? device.str() : "cuda:0"] += bytes;
    runs += g.runs;
    what = together.size() == 1 ? fmt::format("a group of {} runs ({}, {})", g.runs, c.env, c.preset)
                                : fmt::format("{} groups of {} runs in all", together.size(), runs);
    what_on_host = device.is_cpu() ? "" : " for their replay memories";
  }
  const std::int64_t host = host_memory_available();
  if (host >= 0 && on_host > host)
    throw UsageError(fmt::format("{} needs about {} of host memory{}, and this machine has {} available: train fewer "
                                 "runs at once",
                                 what, gb(on_host), what_on_host, gb(host)));
  for (const auto& [device, bytes] : on_device) {
    const std::int64_t free = device_memory_free(torch::Device(device));
    if (free >= 0 && bytes > free)
      throw UsageError(fmt::format("{} needs about {} on {}, which has {} free: train fewer runs at once", what,
                                   gb(bytes), device, gb(free)));
  }
  // Each run keeps episodes.csv, eval.csv and its directory's lock open while the group trains.
  rlimit files{};
  if (::getrlimit(RLIMIT_NOFILE, &files) == 0 && files.rlim_cur != RLIM_INFINITY) {
    const auto needed = static_cast<rlim_t>(3 * runs + 256);
    if (needed > files.rlim_cur && needed <= files.rlim_max) {
      files.rlim_cur = needed;  // raise the soft limit as far as needed, up to the hard one
      ::setrlimit(RLIMIT_NOFILE, &files);
    } else if (needed > files.rlim_cur) {
      throw UsageError(fmt::format("{} keeps about {} files open, and this process may open {} (ulimit -n): train "
                                   "fewer runs at once",
                                   what, needed, files.rlim_max));
    }
  }
}

void check_group_fits(const Config& c, std::int64_t runs, std::int64_t replay_transitions) {
  check_groups_fit({GroupSize{c, runs, replay_transitions}});
}

std::vector<TrainResult> train_group(const std::vector<GroupRun>& group, const TrainOptions& options) {
  if (group.empty()) throw UsageError("a group needs at least one run");
  std::int64_t replay_transitions = 0;
  for (const auto& r : group) {
    validate(r.config, r.dir);
    if (group_key(r.config) != group_key(group.front().config))
      throw UsageError(fmt::format("runs '{}' and '{}' cannot train as one group: they differ in what the update "
                                   "shares: {}",
                                   group.front().dir, r.dir, group_differences(group.front().config, r.config)));
    replay_transitions += r.config.buffer_size;
  }
  check_group_fits(group.front().config, static_cast<std::int64_t>(group.size()), replay_transitions);
  configure_runtime(group.front().config.threads);
  const torch::Device device = resolve_device(group.front().config.device);
  std::vector<Config> configs;
  for (const auto& r : group) configs.push_back(r.config);
  // Each run's directory: locked for the whole group, then started, resumed or left as finished.
  std::vector<std::unique_ptr<DirectoryLock>> locks;
  std::vector<std::unique_ptr<Run>> runs;
  std::vector<std::string> latest(group.size());
  for (std::size_t k = 0; k < group.size(); ++k) {
    const auto& r = group[k];
    std::error_code ec;
    const bool exists = fs::exists(fs::path(r.dir) / "config.toml", ec);
    if (exists) {
      const CheckpointSearch found = find_latest_checkpoint((fs::path(r.dir) / "checkpoints").string());
      warn_skipped(options.observer, static_cast<int>(k), found);
      if (found.latest) latest[k] = *found.latest;
    }
    if (latest[k].empty()) {  // never started, or stopped before its first checkpoint
      if (fs::exists(r.dir, ec)) {
        { const DirectoryLock in_use(r.dir, "run directory"); }  // refuses if a process still writes it
        remove_tree(r.dir);
      }
      create_run_directory(r.dir);
    } else {
      refuse_changes(load_run_config(r.dir), r.config, "'" + r.dir + "'");
    }
    locks.push_back(std::make_unique<DirectoryLock>(r.dir, "run directory"));
    runs.push_back(std::make_unique<Run>(static_cast<int>(k), r.config,
                                         latest[k].empty() ? RunDirectory::create(r.dir, r.config)
                                                           : RunDirectory::reopen(r.dir)));
  }
  auto agents = make_agents(configs, device, /*group=*/true, options.observer);
  std::vector<bool> done(group.size(), false);
  for (std::size_t k = 0; k < group.size(); ++k) {
    if (latest[k].empty()) continue;
    runs[k]->load_checkpoint(latest[k], *agents, device);
    if (options.observer.on_resume) options.observer.on_resume(static_cast<int>(k), latest[k]);
    std::error_code ec;
    done[k] = runs[k]->complete() && fs::exists(fs::path(group[k].dir) / "summary.json", ec);
    if (!done[k]) runs[k]->write_config();
  }
  auto results = run_group(runs, *agents, device.str(), done, options);
  for (std::size_t k = 0; k < group.size(); ++k)
    if (done[k]) {
      results[k].run_dir = group[k].dir;
      results[k].already_complete = true;
    }
  return results;
}

std::vector<int> share_cores(int cores, const std::vector<double>& work) {
  const int n = static_cast<int>(work.size());
  std::vector<int> shares(work.size(), 1);
  if (cores <= n) return shares;
  const double total = std::accumulate(work.begin(), work.end(), 0.0);
  std::vector<double> quota(work.size());
  for (std::size_t g = 0; g < work.size(); ++g)
    quota[g] = (cores - n) * (total > 0.0 ? work[g] / total : 1.0 / n);
  int left = cores - n;
  for (std::size_t g = 0; g < work.size(); ++g) {
    const int whole = static_cast<int>(quota[g]);
    shares[g] += whole;
    left -= whole;
    quota[g] -= whole;
  }
  // The cores the whole parts leave, one each to the largest remainders (the earlier group on a tie).
  std::vector<std::size_t> order(work.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return quota[a] > quota[b]; });
  for (std::size_t i = 0; left > 0 && i < order.size(); ++i, --left) ++shares[order[i]];
  return shares;
}

std::vector<int> host_core_shares(const std::vector<std::vector<GroupRun>>& groups, int cores) {
  if (cores <= 0) cores = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  std::vector<std::size_t> sharing;  // the groups that take a share: those whose runs are not on the CPU
  std::vector<double> work;
  for (std::size_t g = 0; g < groups.size(); ++g) {
    double seconds = 0.0;
    bool takes_share = false;
    for (const auto& r : groups[g]) {
      try {
        if (resolve_device(r.config.device).is_cpu()) continue;
        takes_share = true;
        seconds += env_step_seconds(r.config.env);
      } catch (const std::exception&) {
        // An unknown env or a missing device: the group's own thread fails with that error, as its own.
      }
    }
    if (!takes_share) continue;
    sharing.push_back(g);
    work.push_back(seconds);
  }
  std::vector<int> shares(groups.size(), 0);
  const std::vector<int> split = share_cores(cores, work);
  for (std::size_t i = 0; i < sharing.size(); ++i) shares[sharing[i]] = split[i];
  return shares;
}

std::vector<GroupOutcome> train_groups(const std::vector<std::vector<GroupRun>>& groups,
                                       const std::function<TrainOptions(std::size_t)>& options_of,
                                       std::vector<int> cores) {
  if (groups.empty()) throw UsageError("no groups to train");
  std::vector<GroupSize> together;
  for (const auto& g : groups) {
    if (g.empty()) throw UsageError("a group needs at least one run");
    GroupSize size{g.front().config, static_cast<std::int64_t>(g.size()), 0};
    for (const auto& r : g) size.replay_transitions += r.config.buffer_size;
    together.push_back(size);
  }
  check_groups_fit(together);
  // The env probes only where the caller has not measured the shares already (`ddpg train` prints them).
  if (cores.empty()) cores = host_core_shares(groups);
  if (cores.size() != groups.size()) throw UsageError("train_groups: one core share per group");
  std::vector<GroupOutcome> outcomes(groups.size());
  std::vector<std::thread> threads;
  for (std::size_t g = 0; g < groups.size(); ++g)
    threads.emplace_back([&, g] {
      try {
        TrainOptions options = options_of(g);
        if (options.host_cores == 0) options.host_cores = cores[g];
        const OwnStream stream(resolve_device(groups[g].front().config.device));
        outcomes[g].results = train_group(groups[g], options);
      } catch (const UsageError& e) {
        outcomes[g] = {{}, e.what(), true};
      } catch (const std::invalid_argument& e) {
        outcomes[g] = {{}, e.what(), true};
      } catch (const std::exception& e) {
        outcomes[g] = {{}, e.what(), false};
      }
    });
  for (auto& t : threads) t.join();
  return outcomes;
}

}  // namespace ddpg
