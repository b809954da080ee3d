#include "ddpg/train/bench.h"

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <torch/cuda.h>
#include <ATen/record_function.h>
#include <torch/torch.h>

#include "ddpg/agent/batched_ddpg.h"
#include "ddpg/train/build_info.h"
#include "ddpg/agent/update.h"
#include "ddpg/train/replay_buffer.h"
#include "ddpg/envs/registry.h"
#include "ddpg/base/run_files.h"
#include "ddpg/train/group.h"
#include "ddpg/train/trainer.h"
#include "ddpg/base/errors.h"

namespace ddpg {
namespace {

using Clock = std::chrono::steady_clock;

void synchronize(const torch::Device& device) { synchronize_device(device); }

// Runs fn in rounds until `seconds` have passed; returns seconds per call.
// Device work is waited for before each clock read.
template <typename Fn>
double time_per_call(double seconds, Fn&& fn, const torch::Device& device = torch::kCPU) {
  for (int i = 0; i < 20; ++i) fn();  // warm up
  synchronize(device);
  long long calls = 0;
  const auto t0 = Clock::now();
  double elapsed = 0;
  long long round = 10;
  while (elapsed < seconds) {
    for (long long i = 0; i < round; ++i) fn();
    synchronize(device);
    calls += round;
    round *= 2;
    elapsed = std::chrono::duration<double>(Clock::now() - t0).count();
  }
  return elapsed / static_cast<double>(calls);
}

// One whole `ddpg train` of config in a scratch run directory, removed after: the end-to-end rows.
TrainResult train_in_scratch_dir(const Config& config) {
  const auto dir = std::filesystem::temp_directory_path() / fmt::format("ddpg-bench-{}", ::getpid());
  remove_tree(dir.string());
  const TrainResult r = train(config, dir.string(), TrainOptions{});
  remove_tree(dir.string());
  return r;
}

std::atomic<long long> aten_calls{0};

// ATen operator calls per call of fn: every op the dispatcher records
// (RecordFunction, FUNCTION scope), ops called inside other ops included.
template <typename Fn>
double aten_calls_per_call(Fn&& fn, int calls = 20) {
  aten_calls = 0;
  const auto handle = at::addGlobalCallback(
      at::RecordFunctionCallback([](const at::RecordFunction&) -> std::unique_ptr<at::ObserverContext> {
        ++aten_calls;
        return nullptr;
      }).scopes({at::RecordScope::FUNCTION}));
  for (int i = 0; i < calls; ++i) fn();
  at::removeCallback(handle);
  return static_cast<double>(aten_calls.load()) / calls;
}

}  // namespace

// Training speed on one task with the cleanrl and paper presets: env steps/s after a short random
// warm-up (one batch), every update path that applies, side by side in one sitting.
std::vector<BenchRow> task_training_rows(const BenchOptions& o) {
  std::vector<BenchRow> rows;
  struct Arm {
    std::string name;
    Config config;
  };
  std::vector<Arm> arms;
  arms.push_back({"cleanrl preset", cleanrl_preset()});
  arms.push_back({"paper preset", paper_preset()});
  arms.push_back({"paper preset, no batch norm", paper_preset()});
  arms.back().config.batch_norm = false;
  for (Arm& arm : arms) {
    Config& e = arm.config;
    e.env = o.train_env;
    e.total_timesteps = o.train_steps;
    e.warmup_episodes = 0;
    e.warmup_steps = e.batch_size;
    e.test_episodes = 0;
    e.threads = o.threads;
    e.device = o.device;
    std::string declined;  // why the CPU engine does not train this network, if it does not
    for (const char* engine : {"auto", "reference"}) {
      e.engine = engine;
      const UpdateChoice choice = choose_update(e, resolve_device(o.device));
      const bool fast = choice.path == UpdatePath::kCpuEngine;
      const bool on_cpu = resolve_device(o.device).is_cpu();
      // Where the CPU engine declines the network, the reference row alone says why.
      if (e.engine == "auto" && !fast && on_cpu) {
        declined = choice.why.substr(choice.why.find("declines: ") + 10);
        continue;
      }
      const TrainResult r = train_in_scratch_dir(e);
      const std::string path = fast      ? "CPU engine"
                               : !on_cpu ? "on " + resolve_device(o.device).str()
                               : declined.empty() ? "reference"
                                                  : "reference: the CPU engine declines it (" + declined + ")";
      rows.push_back({fmt::format("train {}, {}{}", o.train_env, arm.name, e.engine == "reference" ? ", reference" : ""),
                      r.steps_per_second, "steps/s",
                      fmt::format("{} nets, batch {}, {} env steps, 1 critic update per step; {}",
                                  fmt::join(e.actor_hidden, "-"), e.batch_size, o.train_steps, path)});
    }
  }
  return rows;
}

// The floor under an aggregate rate: the update's matrix products per env step at the device's FP32 peak.
static BenchRow floor_row(const std::string& what, const Config& c, double steps_per_second) {
  const auto env = make_env(c.env);
  const double flops = BatchedDDPG::flops_per_env_step(c, static_cast<std::int64_t>(env->observation_size()),
                                                       static_cast<std::int64_t>(env->action_size()));
  const double peak = device_fp32_peak(resolve_device(c.device));
  const double measured_us = 1e6 / steps_per_second;
  if (peak <= 0)
    return {what + ": floor", -1, "us",
            fmt::format("{:.1f} MFLOP an env step (the update's matrix products); no FP32 peak known for {}; measured "
                        "{:.2f} us an env step",
                        flops / 1e6, c.device, measured_us)};
  const double floor_us = flops / peak * 1e6;
  return {what + ": floor", floor_us, "us",
          fmt::format("{:.1f} MFLOP an env step (the update's matrix products) at the card's FP32 peak, {:.1f} "
                      "TFLOP/s; measured {:.2f} us an env step: {:.1f}x the floor",
                      flops / 1e6, peak / 1e12, measured_us, measured_us / floor_us)};
}

// Where a group step's time goes: K runs (seeds 1..K) of the preset trained as one group, twice: once
// as they train (the end-to-end speed), once with the device waited for after each phase, so that each
// phase's time is its own (asynchronous device work would otherwise land in the next phase's).
std::vector<BenchRow> group_profile_rows(const BenchOptions& o) {
  std::vector<BenchRow> rows;
  const std::string env = o.train_env.empty() ? preset(o.preset).env : o.train_env;
  for (const int k : o.groups) {
    if (k < 1) throw UsageError("bench --group: a group needs at least one run (got " + std::to_string(k) + ")");
    const auto dir = std::filesystem::temp_directory_path() / fmt::format("ddpg-profile-{}", ::getpid());
    std::vector<GroupRun> runs;
    for (int seed = 1; seed <= k; ++seed) {
      Config c = preset(o.preset);
      c.env = env;
      c.seed = static_cast<std::uint64_t>(seed);
      c.device = o.device;
      c.threads = o.threads;
      c.total_timesteps = o.train_steps;
      c.warmup_episodes = 0;
      c.warmup_steps = std::min<long long>(c.warmup_steps > 0 ? c.warmup_steps : c.batch_size, o.train_steps / 4);
      c.warmup_steps = std::max<long long>(c.warmup_steps, c.batch_size);
      c.checkpoint_every = 0;
      for (const auto& set : o.overrides) apply_override(c, set);
      if (seed == 1) check_overrides_take_effect(c, o.overrides);
      runs.push_back({c, (dir / fmt::format("seed{}", seed)).string()});
    }
    LoopTimes times[2];
    double wall[2];
    for (int synced = 0; synced < 2; ++synced) {
      remove_tree(dir.string());
      times[synced].synchronize = synced == 1;
      TrainOptions options;
      options.times = &times[synced];
      const auto t0 = Clock::now();
      train_group(runs, options);
      wall[synced] = std::chrono::duration<double>(Clock::now() - t0).count();
    }
    remove_tree(dir.string());
    const LoopTimes& t = times[1];
    std::string what = fmt::format("{} preset on {}, K = {}", o.preset, env, k);
    for (const auto& set : o.overrides) what += ", " + set;
    const std::string note = fmt::format("{} env steps a run ({} warm-up), on {}; per group step, device waited for "
                                         "after each phase",
                                         o.train_steps, runs.front().config.warmup_steps, o.device);
    const double per_step = 1e3 / static_cast<double>(std::max(1LL, t.steps));
    const std::pair<const char*, double> parts[] = {
        {"act", t.act},           {"env steps", t.env}, {"update (minibatches, copies, update)", t.update},
        {"bookkeeping", t.bookkeeping}, {"tests", t.tests}, {"checkpoints and run ends", t.checkpoints}};
    double sum = 0;
    for (const auto& [name, seconds] : parts) {
      rows.push_back({fmt::format("{}: {}", what, name), seconds * per_step, "ms", note});
      sum += seconds;
    }
    rows.push_back({fmt::format("{}: all phases", what), sum * per_step, "ms", note});
    const double rate = static_cast<double>(times[0].env_steps) / wall[0];
    rows.push_back({fmt::format("{}: aggregate", what), rate, "steps/s",
                    fmt::format("{} env steps over all runs in {:.1f} s, as it trains (no waits), setup included",
                                times[0].env_steps, wall[0])});
    rows.push_back(floor_row(what, runs.front().config, rate));
  }
  return rows;
}

namespace {

// Raw env speed: a fixed action, resets included.
void env_rows(const BenchOptions& o, std::vector<BenchRow>& rows) {
  for (const auto& id : registered_env_ids()) {
    auto env = make_env(id);
    std::vector<float> obs(env->observation_size());
    std::vector<double> a(env->action_size(), 0.3);
    env->reset(std::uint64_t{0}, obs.data());
    volatile double sink = 0;
    const double t = time_per_call(o.seconds / 4, [&] {
      for (int i = 0; i < 1000; ++i) {
        const StepResult r = env->step(a.data(), obs.data());
        sink = sink + r.reward;
        if (r.terminated || r.truncated) env->reset(std::nullopt, obs.data());
      }
    });
    rows.push_back({"env steps/s " + id, 1000.0 / t, "steps/s", "random-free fixed action, resets included"});
  }
}

// Where the CPU engine runs, each single-agent figure also with the reference update
// (autograd + torch::optim::Adam): a side-by-side ratio from one sitting.
struct Path {
  std::string engine, suffix;
};
std::string path_note(const Path& p, const torch::Device& device) {
  return p.engine == "auto" ? "CPU engine" : device.is_cpu() ? "reference" : "reference on " + device.str();
}

// One agent's update and acting on one path, at batch 64 and 256.
void update_rows(const BenchOptions& o, const torch::Device& device, const Path& path, bool first,
                 std::vector<BenchRow>& rows) {
  Config c = report_preset();
  c.engine = path.engine;
  for (int batch : {64, 256}) {
    c.batch_size = batch;
    c.device = device.str();
    const std::unique_ptr<Update> agent = make_update({c}, 3, 1, device, /*group=*/false);
    ReplayBuffer replay(c.buffer_size, 3, 1);
    Rng rng(1);
    std::vector<float> s(3), a(1);
    for (int i = 0; i < c.buffer_size; ++i) {
      for (auto& x : s) x = static_cast<float>(rng.uniform(-1, 1));
      a[0] = static_cast<float>(rng.uniform(-1, 1));
      replay.add(s.data(), a.data(), rng.uniform(-16, 0), s.data(), false);
    }
    const auto update = [&] {
      replay.sample_rows(batch, rng, agent->minibatch(0));
      agent->update({true});
    };
    // Enough updates first that Adam's moments reach their steady (subnormal-prone) values.
    for (int i = 0; i < 200; ++i) update();
    const double t = time_per_call(o.seconds, update, device);
    rows.push_back({fmt::format("update, batch {}{}", batch, path.suffix), t * 1e3, "ms",
                    "sample + critic + actor + soft updates; " + path_note(path, device)});
    if (batch != 256) continue;
    rows.push_back({"ATen calls per update" + path.suffix, aten_calls_per_call(update), "calls",
                    "recorded operator calls, nested ones included, sampling included"});
    if (first) {
      const double ts = time_per_call(o.seconds / 4, [&] { replay.sample_rows(batch, rng, agent->minibatch(0)); },
                                      device);
      rows.push_back({"replay sample, batch 256", ts * 1e6, "us", "indices + row copies"});
    }
    std::vector<float> mu(1);
    const double ta = time_per_call(o.seconds / 4, [&] { agent->act(s.data(), mu.data()); }, device);
    rows.push_back({"actor forward, 1 observation" + path.suffix, ta * 1e6, "us",
                    "Update::act; " + path_note(path, device)});
  }
}

// K agents as one (BatchedDDPG): an update of all K, on random minibatches; on CUDA a graph replay (its
// status names the kernels it launches). The report preset on Pendulum's shapes, CleanRL's on
// HalfCheetah's (17 observations, 6 actions), there with the fused optimizer kernels and without, and the
// paper's (400-300, batch 64) on HalfCheetah's with its batch norm and without: what batch norm adds (on
// CUDA also with the batch norm written out, fused_batch_norm = false).
void batched_rows(const BenchOptions& o, const torch::Device& device, std::vector<BenchRow>& rows) {
  struct Case {
    const char* preset;
    int obs, act, k, batch;
    bool fused;
    bool batch_norm = false;        // read for the paper preset only
    bool fused_batch_norm = true;   // its batch norm in one call a layer, or written out
  };
  std::vector<Case> cases = {{"report", 3, 1, 1, 64, true},     {"report", 3, 1, 1, 256, true},
                             {"report", 3, 1, 10, 256, true},    {"report", 3, 1, 40, 256, true},
                             {"report", 3, 1, 200, 256, true}};
  for (int k : {1, 10, 30})
    for (bool fused : {true, false})
      if (fused || (device.is_cuda() && fused_kernels_built())) cases.push_back({"cleanrl", 17, 6, k, 256, fused});
  cases.push_back({"paper", 17, 6, 10, 64, true, true});
  if (device.is_cuda()) cases.push_back({"paper", 17, 6, 10, 64, true, true, false});  // the CPU has one form
  cases.push_back({"paper", 17, 6, 10, 64, true, false});
  for (const Case& c : cases) {
    std::vector<std::unique_ptr<AgentState>> starts;
    std::vector<const AgentState*> views;
    Config cf = preset(c.preset);
    cf.batch_size = c.batch;
    cf.fused_optimizer = c.fused;
    if (cf.preset == "paper") {
      cf.batch_norm = c.batch_norm;
      cf.fused_batch_norm = c.fused_batch_norm;
    }
    for (int i = 0; i < c.k; ++i) {
      cf.seed = static_cast<std::uint64_t>(i + 1);
      starts.push_back(initial_state(cf, c.obs, c.act, torch::kCPU));
      views.push_back(starts.back().get());
    }
    device_memory_peak(device);  // resets the peak
    BatchedDDPG agents(views, device);
    Rng rng(2);
    for (int i = 0; i < c.k; ++i) {
      float* rows = agents.minibatch(i);
      for (std::int64_t j = 0; j < c.batch * agents.batch_row_size(); ++j) rows[j] = static_cast<float>(rng.uniform(-1, 1));
    }
    const std::vector<bool> all(static_cast<std::size_t>(c.k), true);
    const double t = time_per_call(o.seconds / 2, [&] { agents.update(all); }, device);
    const std::string what =
        c.obs == 3 ? fmt::format("update of {} agents, batch {}", c.k, c.batch)
        : cf.preset == "paper"
            ? fmt::format("update of {} paper agents (HalfCheetah's shapes, batch {}), batch norm {}", c.k, c.batch,
                          !c.batch_norm ? "off" : c.fused_batch_norm ? "on" : "on, written out")
            : fmt::format("update of {} cleanrl agents (HalfCheetah's shapes){}", c.k, c.fused ? "" : ", ATen optimizer");
    rows.push_back({what, t * 1e3, "ms",
                    fmt::format("BatchedDDPG, {:.1f} us per agent; {}", t * 1e6 / c.k, agents.graph_status())});
    if (const std::int64_t peak = device_memory_peak(device); peak >= 0 && c.obs == 3)
      rows.push_back({fmt::format("device memory of {} agents, batch {}", c.k, c.batch), peak / 1e6, "MB",
                      fmt::format("peak allocated; BatchedDDPG::device_bytes estimates {:.1f} MB",
                                  BatchedDDPG::device_bytes(cf, c.obs, c.act, c.k) / 1e6)});
  }
}

// Whole training runs on Pendulum, the report preset and batch 64.
void end_to_end_rows(const BenchOptions& o, const Path& path, const torch::Device& device, std::vector<BenchRow>& rows) {
  if (o.end_to_end) {
    Config e = report_preset();
    e.episodes = o.end_to_end_episodes;
    e.test_episodes = 0;
    e.threads = o.threads;
    e.device = o.device;
    e.engine = path.engine;
    for (int batch : {256, 64}) {
      e.batch_size = batch;
      const TrainResult r = train_in_scratch_dir(e);
      rows.push_back({fmt::format("train Pendulum-v1, {}{}", batch == 256 ? "report preset" : "batch 64", path.suffix),
                      r.steps_per_second, "steps/s",
                      fmt::format("256-64 nets, batch {}, {} episodes after warm-up, 1 update per step; {}", batch,
                                  e.episodes, path_note(path, device))});
    }
  }
}

}  // namespace

std::vector<BenchRow> run_benchmarks(const BenchOptions& o) {
  configure_runtime(o.threads);
  const torch::Device device = resolve_device(o.device);
  if (!o.groups.empty()) return group_profile_rows(o);
  if (!o.train_env.empty()) return task_training_rows(o);
  std::vector<BenchRow> rows;
  env_rows(o, rows);
  std::vector<Path> paths{{"reference", ""}};
  if (choose_update(report_preset(), device).path == UpdatePath::kCpuEngine)
    paths = {{"auto", ""}, {"reference", ", reference"}};
  for (const Path& path : paths) {
    torch::manual_seed(0);
    update_rows(o, device, path, &path == &paths.front(), rows);
    if (&path == &paths.front() && (device.is_cuda() || o.batched)) batched_rows(o, device, rows);
    end_to_end_rows(o, path, device, rows);
  }
  return rows;
}

}  // namespace ddpg
