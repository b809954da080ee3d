// ddpg train: one training run into a run directory.
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <ctime>
#include <filesystem>
#include <iostream>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <unordered_set>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "commands.h"
#include "ddpg/train/bench.h"
#include "ddpg/train/build_info.h"
#include "ddpg/agent/update.h"
#include "ddpg/base/config.h"
#include "ddpg/base/errors.h"
#include "ddpg/base/group_file.h"
#include "ddpg/base/run_files.h"
#include "ddpg/train/group.h"
#include "ddpg/train/trainer.h"
#ifdef DDPG_HAVE_RENDER
#include "ddpg/policy/render.h"
#endif

namespace ddpg::cli {
namespace {

std::atomic<int> stop_signal{0};
static_assert(std::atomic<int>::is_always_lock_free, "the signal handler needs a lock-free atomic");

int wake_pipe[2] = {-1, -1};

extern "C" void on_stop_signal(int sig) {
  if (stop_signal.load() != 0) _exit(128 + sig);
  stop_signal.store(sig);
  const char byte = 1;
  if (wake_pipe[1] >= 0) (void)!::write(wake_pipe[1], &byte, 1);
}

// The live progress line: "\r" on a terminal after every episode, else a
// plain line every `every` episodes and at the end.
class ProgressLine {
 public:
  // The budget: `episodes` training episodes, or `total_steps` env steps when > 0.
  ProgressLine(int episodes, std::int64_t total_steps, bool interactive)
      : episodes_(episodes), total_steps_(total_steps), interactive_(interactive) {}
  void operator()(int, const EpisodeRecord& r) {
    if (!first_) first_ = r;  // where this session began
    const bool last = total_steps_ > 0 ? false : r.episode + 1 == episodes_;
    if (!interactive_ && (r.episode + 1) % 10 != 0 && !last) return;
    const double elapsed = std::chrono::duration<double>(Clock::now() - t0_).count();
    const auto steps = r.total_steps - (first_->total_steps - first_->length);
    const double rate = static_cast<double>(steps) / std::max(elapsed, 1e-9);
    const int done = r.episode + 1 - first_->episode;
    const double eta = total_steps_ > 0 ? static_cast<double>(total_steps_ - r.total_steps) / std::max(rate, 1e-9)
                                        : elapsed / std::max(done, 1) * (episodes_ - r.episode - 1);
    const std::string where = total_steps_ > 0 ? fmt::format("episode {}, step {}/{}", r.episode + 1, r.total_steps, total_steps_)
                                               : fmt::format("episode {}/{}", r.episode + 1, episodes_);
    const std::string line = fmt::format("{}  return {:9.2f}  eps {:.3f}  {:6.0f} steps/s  ETA {}", where,
                                         r.episode_return, r.eps, rate, duration_text(eta));
    if (interactive_) std::cout << '\r' << line << "\033[K" << (last ? "\n" : "") << std::flush;
    else std::cout << line << std::endl;
  }

 private:
  using Clock = std::chrono::steady_clock;
  int episodes_;
  std::int64_t total_steps_;
  bool interactive_;
  Clock::time_point t0_ = Clock::now();
  std::optional<EpisodeRecord> first_;
};

// --render-every K: the first test episode after every K-th training episode
// (and the last) as RUN/renders/episode-<k>.gif.
std::function<StepObserver(int, int, int)> test_episode_gifs(const Config& config, const std::string& run_dir, int every) {
#ifndef DDPG_HAVE_RENDER
  (void)config, (void)run_dir, (void)every;
  throw UsageError("--render-every: this ddpg was built without rendering (Cairo, giflib)");
#else
  return [=](int, int after_episode, int test_episode) -> StepObserver {
    const bool last = after_episode + 1 == config.episodes;
    if (test_episode != 0 || ((after_episode + 1) % every != 0 && !last)) return nullptr;
    const auto dir = std::filesystem::path(run_dir) / "renders";
    std::filesystem::create_directories(dir);
    std::shared_ptr<AnimationWriter> gif =
        make_animation_writer((dir / fmt::format("episode-{:05d}.gif", after_episode + 1)).string(), 30);
    const std::string env = config.env;
    return [gif, env, after_episode](const Env& e, const std::vector<double>& a, int t, double total, bool over) {
      gif->add(draw_env(e, a, fmt::format("{}  after episode {}  t {}  R {:.1f}", env, after_episode + 1, t, total), 250,
                        250));
      if (over) gif->finish();
    };
  };
#endif
}

// A group's progress: a line as runs finish, and every 10 s a count of episodes and env steps. With
// several groups in the process (their own threads), each line starts with its group's name and is
// written whole.
class GroupProgress {
 public:
  GroupProgress(std::size_t runs, std::string prefix) : episodes_(runs, 0), prefix_(std::move(prefix)) {}
  void episode(int run, const EpisodeRecord& r) {
    episodes_[static_cast<std::size_t>(run)] = r.episode + 1;
    steps_ += r.length;
    const double elapsed = std::chrono::duration<double>(Clock::now() - t0_).count();
    if (elapsed < next_) return;
    next_ = elapsed + 10;
    const int fewest = *std::min_element(episodes_.begin(), episodes_.end());
    say(fmt::format("{} elapsed: {} runs, fewest episodes done {}, {:.0f} env steps/s over the group", duration_text(elapsed),
                    episodes_.size(), fewest, steps_ / std::max(elapsed, 1e-9)));
  }
  void finished(const TrainResult& r) {
    say(fmt::format("finished {}: final test return {:.2f} ({} env steps)", r.run_dir, r.final_test_mean, r.total_steps));
  }
  void say(const std::string& line) const {
    static std::mutex out;
    const std::lock_guard<std::mutex> lock(out);
    std::cout << prefix_ << line << "\n" << std::flush;
  }

 private:
  using Clock = std::chrono::steady_clock;
  std::vector<int> episodes_;
  std::string prefix_;
  double steps_ = 0, next_ = 10;
  Clock::time_point t0_ = Clock::now();
};

// The options of one group's training: its progress lines, the stop signal.
TrainOptions group_options(const std::vector<GroupRun>& runs, const std::string& prefix) {
  TrainOptions options;
  auto progress = std::make_shared<GroupProgress>(runs.size(), prefix);
  options.observer.on_episode = [progress](int run, const EpisodeRecord& r) { progress->episode(run, r); };
  options.observer.on_run_finished = [progress](int, const TrainResult& r) { progress->finished(r); };
  options.observer.on_regroup = [progress](int runs, int from) {
    progress->say(fmt::format("regrouped: the {} unfinished runs go on as a group of {} (of {} before)", runs, runs, from));
  };
  print_resume_messages(options.observer, /*warnings_only=*/true);  // not a "from" line for each of up to 200 seeds
  options.stop_signal = install_stop_handlers();
  return options;
}

std::string update_line(const std::vector<GroupRun>& runs) {
  return describe(choose_update(runs.front().config, resolve_device(runs.front().config.device), /*group=*/true));
}

// The end of a group command: "done", or how the stop signal left it.
int group_command_end(const std::vector<std::vector<TrainResult>>& results, double wall) {
  long long steps = 0;
  std::size_t runs = 0;
  int stopped = 0;
  for (const auto& group : results)
    for (const auto& r : group) {
      steps += r.total_steps;
      stopped = std::max(stopped, r.stopped_by_signal);
      ++runs;
    }
  if (stopped) {
    std::cout << fmt::format("stopped by SIG{}; every unfinished run checkpointed. Continue with the same command.\n",
                             sigabbrev_np(stopped) ? sigabbrev_np(stopped) : "?");
    return 128 + stopped;
  }
  if (results.size() == 1) std::cout << fmt::format("done: {} runs, {} env steps in {:.1f} s\n", runs, steps, wall);
  else std::cout << fmt::format("done: {} runs in {} groups, {} env steps in {:.1f} s\n", runs, results.size(), steps, wall);
  return 0;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

int run_group_command(std::vector<GroupRun> runs, const std::string& what) {
  TrainOptions options = group_options(runs, "");
  std::cout << fmt::format("ddpg train: {} runs as one batched group on {} ({})\nupdate: {}\n", runs.size(),
                           runs.front().config.device, what, update_line(runs))
            << std::flush;
  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<TrainResult> results = train_group(runs, options);
  return group_command_end({results}, seconds_since(t0));
}

// Several groups at once (train_groups, group.h): each its own thread (and stream), one failing leaving
// the others to train on. Exit 1 when one failed (2 when every failure was a usage error).
int run_groups_command(const std::vector<std::vector<GroupRun>>& groups, const std::vector<std::string>& names) {
  std::size_t runs = 0;
  for (const auto& g : groups) runs += g.size();
  std::cout << fmt::format("ddpg train: {} batched groups at once, {} runs, each group on its own host thread{}\n",
                           groups.size(), runs,
                           resolve_device(groups.front().front().config.device).is_cuda() ? " and CUDA stream" : "");
  // Each CUDA group's share of the host's cores, printed and then passed on: what it says is what is used.
  const std::vector<int> cores = host_core_shares(groups);
  for (std::size_t g = 0; g < groups.size(); ++g)
    std::cout << fmt::format("  [{}] {} runs on {}{}; update: {}\n", names[g], groups[g].size(),
                             groups[g].front().config.device,
                             cores[g] > 0 ? fmt::format(", {} host cores for its envs and tests", cores[g]) : "",
                             update_line(groups[g]));
  std::cout << std::flush;
  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<GroupOutcome> outcomes = train_groups(
      groups, [&](std::size_t g) { return group_options(groups[g], "[" + names[g] + "] "); }, cores);
  std::vector<std::vector<TrainResult>> results;
  int failed = 0;
  bool usage_only = true;
  for (std::size_t g = 0; g < outcomes.size(); ++g) {
    if (outcomes[g].error.empty()) {
      results.push_back(outcomes[g].results);
      continue;
    }
    ++failed;
    usage_only = usage_only && outcomes[g].usage_error;
    std::cerr << fmt::format("ddpg: group {} failed: {}\n", names[g], outcomes[g].error);
  }
  const int end = group_command_end(results, seconds_since(t0));
  if (failed == 0) return end;
  std::cerr << fmt::format("ddpg: {} of {} groups failed; the others {}\n", failed, groups.size(),
                           end == 0 ? "finished" : "checkpointed");
  return usage_only ? 2 : 1;
}

struct TrainArgs {
  std::string resume_dir;
  std::string seeds;
  std::vector<std::string> group_files;
  std::string config_path;
  std::string preset_name;
  std::vector<std::string> overrides;
  long long seed = -1;
  std::string device;
  std::string env;
  std::string out;
  int render_every = 0;
  bool help_config = false;
  bool print_config = false;
};

std::string default_run_dir(const Config& c) {
  const std::time_t now = std::time(nullptr);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y%m%d-%H%M%S", std::localtime(&now));
  return fmt::format("runs/{}_{}_seed{}_{}", c.env, c.noise, c.seed, stamp);
}

// A group's runs from its files, or from a directory with one (group.toml, from --seeds); none: {}.
std::vector<std::string> group_files_of(const TrainArgs& args) {
  std::error_code ec;
  if (!args.resume_dir.empty() && std::filesystem::exists(std::filesystem::path(args.resume_dir) / "group.toml", ec))
    return {(std::filesystem::path(args.resume_dir) / "group.toml").string()};
  return args.group_files;
}

int train_group_files(const TrainArgs& args, const std::vector<std::string>& files) {
  if (!args.config_path.empty() || !args.preset_name.empty() || !args.out.empty() || !args.seeds.empty() ||
      args.seed >= 0 || !args.env.empty())
    throw UsageError("--group (and --resume of a group) take the runs' own configs: only --set and --device apply");
  std::vector<std::vector<GroupRun>> groups;
  std::vector<std::string> names;
  for (const auto& file : files) {
    std::vector<GroupRun> runs = read_group_file(file);
    for (auto& r : runs) {
      for (const auto& o : args.overrides) apply_override(r.config, o);
      check_overrides_take_effect(r.config, args.overrides);
      if (!args.device.empty()) r.config.device = args.device;
    }
    groups.push_back(std::move(runs));
    names.push_back(std::filesystem::path(file).stem().string());
  }
  for (std::size_t g = 0; g < names.size(); ++g)
    for (std::size_t h = 0; h < g; ++h) {
      if (std::filesystem::weakly_canonical(files[g]) == std::filesystem::weakly_canonical(files[h]))
        throw UsageError("--group: '" + files[g] + "' is named twice");
      if (names[g] == names[h]) {  // DIR/group.toml of two --seeds groups: named by their paths
        for (std::size_t i = 0; i < names.size(); ++i) names[i] = files[i];
      }
    }
  if (groups.size() == 1) return run_group_command(std::move(groups.front()), files.front());
  return run_groups_command(groups, names);
}

// The run's config: the resumed run's, or a preset; then --config's file, --set, --env, --seed, --device.
Config config_of(const TrainArgs& args) {
  Config config = !args.resume_dir.empty() ? load_run_config(args.resume_dir)
                  : args.preset_name.empty() ? report_preset()
                                             : preset(args.preset_name);
  std::string source = !args.resume_dir.empty() ? args.resume_dir + "/config.toml"
                       : args.preset_name.empty() ? "defaults"
                                                  : "preset " + args.preset_name;
  if (!args.config_path.empty()) {
    // The file's keys apply on top of --preset (a `preset` key in the file resets to that preset first).
    std::string text;
    try {
      text = read_text_file(args.config_path);
    } catch (const Error& e) {
      throw UsageError(std::string("config file: ") + e.what());
    }
    apply_toml(config, text, args.config_path);
    source = args.config_path;
  }
  for (const auto& o : args.overrides) apply_override(config, o);
  if (!args.env.empty()) config.env = args.env;
  if (args.seed >= 0) config.seed = static_cast<std::uint64_t>(args.seed);
  if (!args.device.empty()) config.device = args.device;
  validate(config, args.overrides.empty() ? source : source + " with --set");
  check_overrides_take_effect(config, args.overrides);
  return config;
}

int train_seed_group(const TrainArgs& args, const Config& config) {
  // DIR/seed<N>/ for each seed, their configs in DIR/configs/, the group in DIR/group.toml:
  // none of them written for a group that this machine cannot hold.
  const std::vector<std::uint64_t> seeds = parse_seed_list(args.seeds, "--seeds");
  const auto count = static_cast<std::int64_t>(seeds.size());
  check_group_fits(config, count, count * config.buffer_size);
  const std::string dir = args.out.empty() ? default_run_dir(config) : args.out;
  create_run_directory(dir);
  GroupFiles group{(std::filesystem::path(dir) / "group.toml").string(), {}};
  std::vector<GroupRun> runs;
  for (auto seed : seeds) {
    Config c = config;
    c.seed = seed;
    group.members.push_back({c, fmt::format("seed{}", seed), fmt::format("configs/seed{}.toml", seed)});
    runs.push_back({c, (std::filesystem::path(dir) / group.members.back().dir).string()});
  }
  write_group_files(group);
  return run_group_command(std::move(runs), dir + "/group.toml");
}

// One run: started, or resumed from its latest checkpoint.
int train_single(const TrainArgs& args, const Config& config) {
  const std::string run_dir =
      !args.resume_dir.empty() ? args.resume_dir : args.out.empty() ? default_run_dir(config) : args.out;
  TrainOptions options;
  options.observer.on_episode = ProgressLine(config.episodes, config.total_timesteps, isatty(STDOUT_FILENO));
  if (args.render_every > 0) options.observer.watch_test_episode = test_episode_gifs(config, run_dir, args.render_every);
  print_resume_messages(options.observer);
  options.stop_signal = install_stop_handlers();
  TrainResult r;
  if (!args.resume_dir.empty()) {
    const std::string budget = config.total_timesteps > 0 ? fmt::format("{} env steps", config.total_timesteps)
                                                          : fmt::format("{} episodes", config.episodes);
    std::cout << fmt::format("ddpg train: resuming {} ({})\n", args.resume_dir, budget) << std::flush;
    r = resume(args.resume_dir, config, options);
    if (r.already_complete) {
      std::cout << "nothing to do: the run has completed its " << budget << "\n";
      return 0;
    }
  } else {
    // The random warm-up: whole episodes (the report's) or steps (CleanRL's), never both (validate).
    const int w = config.warmup_episodes;
    const std::string warmup =
        config.warmup_steps > 0 ? fmt::format("the first {} steps random", config.warmup_steps)
        : w == 0                ? std::string("no random warm-up")
        : config.total_timesteps > 0 ? fmt::format("the first {} random", w == 1 ? "episode" : fmt::format("{} episodes", w))
                                     : fmt::format("+{} random warm-up episode{}", w, w == 1 ? "" : "s");
    const std::string budget = (config.total_timesteps > 0 ? fmt::format("{} env steps", config.total_timesteps)
                                                           : fmt::format("{} episodes", config.episodes)) +
                               " (" + warmup + ")";
    std::cout << fmt::format("ddpg train: {} / {} preset / {} noise / seed {} / {} on {} -> {}\nupdate: {}\n",
                             config.env, config.preset, config.noise, config.seed, budget, config.device, run_dir,
                             describe(choose_update(config, resolve_device(config.device))))
              << std::flush;
    r = train(config, run_dir, options);
  }
  if (r.stopped_by_signal) {
    std::cout << fmt::format("\nstopped by {} after {} env steps; checkpoint written. Continue with: ddpg train "
                             "--resume {}\n",
                             sigabbrev_np(r.stopped_by_signal) ? std::string("SIG") + sigabbrev_np(r.stopped_by_signal)
                                                               : std::to_string(r.stopped_by_signal),
                             r.total_steps, r.run_dir);
    return 128 + r.stopped_by_signal;
  }
  const int final_episodes = config.final_test_episodes > 0 ? config.final_test_episodes : config.test_episodes;
  const std::string test = final_episodes > 0
                               ? fmt::format("final test return {:.2f} +- {:.2f} over {} episodes", r.final_test_mean,
                                             r.final_test_std, final_episodes)
                               : std::string("no test episodes");
  std::cout << fmt::format("done: {} env steps in {:.1f} s ({:.0f} training steps/s); {}\nrun directory: {}\n",
                           r.total_steps, r.wall_seconds, r.steps_per_second, test, r.run_dir);
  return 0;
}

int run_train(const TrainArgs& args) {
  if (args.help_config) {
    std::cout << "Config keys (TOML files, --set key=value). Defaults are the report preset.\n\n"
              << config_reference();
    return 0;
  }
  if (!args.resume_dir.empty() &&
      (!args.config_path.empty() || !args.preset_name.empty() || !args.out.empty() || !args.env.empty()))
    throw UsageError("--resume takes the run's own config: use --set for the keys that may change, not "
                     "--config, --preset, --env or --out");
  if (const auto files = group_files_of(args); !files.empty()) return train_group_files(args, files);
  if (!args.seeds.empty() && (!args.resume_dir.empty() || args.seed >= 0))
    throw UsageError("--seeds names every seed of the group: not with --seed or --resume");
  const Config config = config_of(args);
  if (args.print_config) {
    std::cout << to_toml(config);
    return 0;
  }
  if (!args.seeds.empty()) return train_seed_group(args, config);
  return train_single(args, config);
}

struct BenchArgs {
  BenchOptions options;
  bool json = false;
  bool quick = false;
};

int run_bench(const BenchArgs& args) {
  BenchOptions o = args.options;
  if (args.quick) {
    o.seconds = 0.2;
    o.end_to_end_episodes = 1;
    o.train_steps = std::min<long long>(o.train_steps, 600);
  }
  const auto rows = run_benchmarks(o);
  const BuildInfo b = build_info();
  const UpdateChoice choice = choose_update(report_preset(), resolve_device(o.device));
  std::string engine = choice.path == UpdatePath::kCpuEngine ? describe(choice)
                       : choice.path == UpdatePath::kBatched ? "on " + resolve_device(o.device).str() + ": " + choice.why
                                                             : describe(choice);
  if (choice.path == UpdatePath::kBatched)
    engine += " (each BatchedDDPG row's note says what ran)";
  if (args.json) {
    nlohmann::json j;
    j["torch"] = b.torch_version;
    j["blas"] = b.blas_at_runtime;
    j["cpu_engine"] = choice.path == UpdatePath::kCpuEngine;
    j["engine"] = engine;
    j["threads"] = o.threads;
    j["device"] = o.device;
    j["results"] = nlohmann::json::array();
    for (const auto& r : rows)
      j["results"].push_back({{"name", r.name}, {"value", r.value}, {"unit", r.unit}, {"note", r.note}});
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::cout << fmt::format("LibTorch {}, BLAS: {}, update: {}, threads: {}, device: {}\n\n", b.torch_version,
                           b.blas_at_runtime, engine, o.threads, o.device);
  std::size_t width = 46;
  for (const auto& r : rows) width = std::max(width, r.name.size());
  std::cout << fmt::format("| {:<{}} | {:>12} | {:<8} | {} |\n|{:-<{}}|{:->14}|{:-<10}|{:-<6}|\n", "measurement", width,
                           "value", "unit", "note", "", width + 2, "", "", "");
  for (const auto& r : rows)
    std::cout << fmt::format("| {:<{}} | {:>12.4g} | {:<8} | {} |\n", r.name, width, r.value, r.unit, r.note);
  return 0;
}

}  // namespace

int stop_wake_fd() { return wake_pipe[0]; }

const std::atomic<int>* install_stop_handlers() {
  if (wake_pipe[0] < 0 && ::pipe2(wake_pipe, O_CLOEXEC | O_NONBLOCK) != 0) wake_pipe[0] = wake_pipe[1] = -1;
  struct sigaction action {};
  action.sa_handler = on_stop_signal;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
  sigaction(SIGUSR1, &action, nullptr);  // Slurm's warning before a time limit (--signal)
  return &stop_signal;
}

std::vector<Command> add_train_commands(CLI::App& app) {
  auto* train = app.add_subcommand("train", "train a DDPG agent (Algorithm 1) and write a run directory");
  auto args = std::make_shared<TrainArgs>();
  train->add_option("--config", args->config_path, "TOML config file (configs/*.toml)");
  train->add_option("--resume", args->resume_dir, "continue the run in this directory from its latest checkpoint");
  train->add_option("--preset", args->preset_name, "base preset: report (default), paper or cleanrl");
  train->add_option("--env", args->env, "environment id (ddpg env list; overrides the config's)");
  train->add_option("--set", args->overrides, "override a key: --set gamma=0.99 (repeatable)");
  train->add_option("--seed", args->seed, "seed (overrides the config's)")->check(kNonNegative);
  train->add_option("--seeds", args->seeds,
                    "train these seeds as one batched group (1-10, 1,3,5): OUT/seed<N>/, resumable with --resume OUT");
  train->add_option("--group", args->group_files,
                    "train the runs a group file lists as one batched group; repeated, several groups at once "
                    "(each its own thread, and on CUDA its own stream)");
  train->add_option("--device", args->device, "cpu, cuda, cuda:N or auto (overrides the config's)");
  train->add_option("--out", args->out, "run directory (default runs/<env>_<noise>_seed<N>_<time>)");
  train->add_option("--render-every", args->render_every,
                    "draw the first test episode every K episodes into RUN/renders/ (GIF)")
      ->check(kNonNegative);
  train->add_flag("--help-config", args->help_config, "list every config key with defaults and sources");
  train->add_flag("--print-config", args->print_config, "print the effective config as TOML and exit");
  auto* bench = app.add_subcommand("bench", "measure env, acting, update and training speed");
  auto b = std::make_shared<BenchArgs>();
  bench->add_option("--threads", b->options.threads, "LibTorch intra-op threads")->check(kPositive);
  bench->add_option("--seconds", b->options.seconds, "target seconds per measurement")->check(kPositive);
  bench->add_option("--episodes", b->options.end_to_end_episodes, "training episodes of the end-to-end run")
      ->check(kPositive);
  bench->add_option("--device", b->options.device, "cpu, cuda, cuda:N or auto (update, acting, training)");
  bench->add_flag("--json", b->json, "machine-readable output");
  bench->add_flag("--quick", b->quick, "short measurements (a smoke test)");
  bench->add_flag("--batched", b->options.batched, "also time the update of K agents as one (always on CUDA)");
  bench->add_option("--env", b->options.train_env,
                    "only training speed on this env (a MuJoCo task, say) with the cleanrl and paper presets, each "
                    "update path side by side");
  bench->add_option("--steps", b->options.train_steps, "env steps of each --env training run")->check(kPositive);
  bench->add_option("--group", b->options.groups,
                    "only where a group step's time goes, for groups of these sizes (1,10,200), each run --steps "
                    "env steps of --preset on --env")
      ->delimiter(',')
      ->check(kPositive);
  bench->add_option("--preset", b->options.preset, "the preset of --group's runs: report (default), paper or cleanrl");
  bench->add_option("--set", b->options.overrides, "--group's runs with this key changed: --set fused_optimizer=false");
  return {{train, [args] { return run_train(*args); }}, {bench, [b] { return run_bench(*b); }}};
}

}  // namespace ddpg::cli
