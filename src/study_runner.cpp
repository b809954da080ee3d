// `ddpg study`, the local launcher: every unfinished run of a study as a child
// `ddpg train` process (process.h), N at a time. The planning (what each run
// needs) and the scheduling (which run next, how far along) are here; starting
// and waiting for processes is process.h's.
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>

#include <fmt/format.h>
#include <torch/cuda.h>

#include "ddpg/checkpoint.h"
#include "ddpg/envs/registry.h"
#include "ddpg/errors.h"
#include "ddpg/group_file.h"
#include "ddpg/process.h"
#include "ddpg/run_directory.h"
#include "ddpg/run_files.h"
#include "ddpg/study.h"
#include "ddpg/trainer.h"

namespace ddpg {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

enum class RunState { kDone, kResume, kStart };

// Where one run stands, and what running the study must do with it.
struct Task {
  const StudyRun* run = nullptr;
  RunState state = RunState::kStart;
  std::vector<std::string> resume_sets;  // --set key=value for keys a resume may change
  long long expected = 0;                // env steps when finished (an upper bound)
  long long steps_at_start = 0;          // env steps done before this invocation
};

long long expected_steps(const Config& c) {
  return static_cast<long long>(c.warmup_episodes + c.episodes) * make_env(c.env)->spec().max_episode_steps;
}

// Env steps a run directory has recorded: the last row of episodes.csv.
long long recorded_steps(const fs::path& dir) {
  std::ifstream in(dir / "episodes.csv");
  std::string line, last;
  std::getline(in, line);  // header
  while (std::getline(in, line))
    if (!line.empty()) last = line;
  if (last.empty()) return 0;
  try {
    return std::stoll(last.substr(last.find(',') + 1));
  } catch (...) {
    return 0;
  }
}

Task plan(const StudyRun& run, const fs::path& out) {
  Task task;
  task.run = &run;
  task.expected = expected_steps(run.config);
  const fs::path dir = out / run.dir;
  std::error_code ec;
  const bool finished = fs::exists(dir / "summary.json", ec);
  const bool resumable = fs::exists(dir / "config.toml", ec) &&
                         find_latest_checkpoint((dir / "checkpoints").string()).latest.has_value();
  if (!finished && !resumable) return task;  // never started, or stopped before its first checkpoint
  const Config existing = load_config_file((dir / "config.toml").string());
  for (const auto& key : differing_keys(existing, run.config)) {
    if (!resume_may_change(key))
      throw UsageError(fmt::format("{}: the study now sets a different '{}' than the run was started with; "
                                   "use another --out for a changed study",
                                   dir.string(), key));
    task.resume_sets.push_back(key + "=" + value_text(run.config, key));
  }
  if (finished && existing.episodes > run.config.episodes)
    throw UsageError(fmt::format("{}: finished {} episodes, more than the study's {}; use another --out",
                                 dir.string(), existing.episodes, run.config.episodes));
  task.steps_at_start = recorded_steps(dir);
  task.state = finished && task.resume_sets.empty() ? RunState::kDone : RunState::kResume;
  return task;
}

std::string run_name(const Study& study, const Task& t) {
  return fmt::format("{} seed {}", study.arms[static_cast<std::size_t>(t.run->arm)].name, t.run->seed);
}
std::string file_stem(const Study& study, const Task& t) {
  return fmt::format("{}_seed{}", study.arms[static_cast<std::size_t>(t.run->arm)].name, t.run->seed);
}

// The `ddpg train` arguments of a task; a start gets its config file first.
std::vector<std::string> train_args(const Study& study, const Task& t, const fs::path& out) {
  const std::string dir = (out / t.run->dir).string();
  if (t.state == RunState::kResume) {
    std::vector<std::string> args = {"train", "--resume", dir};
    for (const auto& s : t.resume_sets) args.insert(args.end(), {"--set", s});
    return args;
  }
  std::error_code ec;
  if (fs::exists(dir, ec)) {
    { const DirectoryLock in_use(dir, "run directory"); }  // refuses if a process still writes it
    remove_tree(dir);  // a start that never reached a checkpoint
  }
  const std::string config = (out / "configs" / (file_stem(study, t) + ".toml")).string();
  write_file_atomically(config, to_toml(t.run->config));
  return {"train", "--config", config, "--out", dir};
}

std::string last_line_of(const std::string& path) {
  std::ifstream in(path);
  std::string line, last;
  while (std::getline(in, line))
    if (line.find_first_not_of(" \r\t") != std::string::npos) last = line;
  const auto cr = last.rfind('\r');
  return cr == std::string::npos ? last : last.substr(cr + 1);
}

// "final test return -152.1 (60400 env steps)"
std::string outcome(const fs::path& dir) {
  try {
    const RunSummary s = read_run_summary(dir.string());
    return fmt::format("final test return {:.1f} ({} env steps)", s.final_test_mean, s.total_steps);
  } catch (const std::exception& e) {
    return std::string("no summary: ") + e.what();
  }
}

// What one training process does: one run, or a batched group of runs.
struct Unit {
  std::string name;
  std::vector<Task*> tasks;
  std::vector<std::string> args;  // of `ddpg train`
  std::string log;
  long long remaining() const {
    long long n = 0;
    for (const auto* t : tasks) n += t->expected - t->steps_at_start;
    return n;
  }
};

// A unit's training process while it runs.
struct Running {
  Unit* unit;
  std::unique_ptr<ChildProcess> process;
  Clock::time_point started = Clock::now();
  bool asked_to_stop = false;
};

// Batched groups: the unfinished runs, grouped by what their update shares,
// each group's configs (with its device) and group file written into the study.
std::vector<Unit> group_units(const Study& study, std::vector<Task*>& todo, const fs::path& out,
                              const StudyOptions& options) {
  std::vector<std::string> keys;
  std::vector<std::vector<Task*>> groups;
  for (Task* t : todo) {
    Config c = t->run->config;
    c.device = "group";  // assigned below
    const std::string key = group_key(c);
    const auto it = std::find(keys.begin(), keys.end(), key);
    if (it == keys.end()) {
      keys.push_back(key);
      groups.push_back({t});
    } else {
      groups[static_cast<std::size_t>(it - keys.begin())].push_back(t);
    }
  }
  int gpus = 1;
  if (options.device == "cuda") {
    gpus = static_cast<int>(torch::cuda::device_count());
    if (gpus < 1) throw UsageError("study --device cuda: no CUDA device is visible");
  }
  std::error_code ec;
  fs::create_directories(out / "groups", ec);
  std::vector<Unit> units;
  for (std::size_t g = 0; g < groups.size(); ++g) {
    Unit u;
    const Config& first = groups[g].front()->run->config;
    u.name = fmt::format("group{}_{}", g, first.env);
    const std::string device = options.device == "cuda" ? fmt::format("cuda:{}", g % static_cast<std::size_t>(gpus))
                                                        : options.device;
    std::vector<GroupEntry> entries;
    for (Task* t : groups[g]) {
      Config c = t->run->config;
      c.device = device;
      const std::string config = "configs/" + file_stem(study, *t) + ".toml";
      write_file_atomically((out / config).string(), to_toml(c));
      entries.push_back({"../" + t->run->dir, "../" + config});
      u.tasks.push_back(t);
    }
    const std::string file = (out / "groups" / (u.name + ".toml")).string();
    write_group_file(file, entries);
    u.args = {"train", "--group", file};
    u.log = (out / "logs" / (u.name + ".log")).string();
    units.push_back(std::move(u));
  }
  return units;
}

}  // namespace

StudyProgress run_study(const Study& study, const StudyOptions& options) {
  const fs::path out(options.out);
  std::error_code ec;
  fs::create_directories(out / "logs", ec);
  fs::create_directories(out / "configs", ec);
  if (ec) throw Error("cannot create study directory '" + options.out + "': " + ec.message());
  const DirectoryLock lock(options.out, "study directory");

  std::vector<Task> tasks;
  for (const auto& run : study.runs) tasks.push_back(plan(run, out));
  write_file_atomically((out / "study.toml").string(), study.text);
  std::vector<Task*> todo;
  for (auto& t : tasks)
    if (t.state != RunState::kDone) todo.push_back(&t);
  auto log_path = [&](const Task& t) { return (out / "logs" / (file_stem(study, t) + ".log")).string(); };
  std::vector<Unit> units;
  if (options.batched || options.device != "cpu") {
    units = group_units(study, todo, out, options);
  } else {
    for (Task* t : todo) units.push_back({run_name(study, *t), {t}, {}, log_path(*t)});
  }
  // Longest first: with N at a time, the last ones to finish are short.
  std::vector<Unit*> queue;
  for (auto& u : units) queue.push_back(&u);
  std::stable_sort(queue.begin(), queue.end(), [](const Unit* a, const Unit* b) { return a->remaining() > b->remaining(); });

  StudyProgress progress;
  progress.done = static_cast<int>(tasks.size() - todo.size());
  std::cout << fmt::format("study '{}': {} arms x {} seeds = {} runs in {}; {} finished already, {} to run, {} at a time{}\n",
                           study.name, study.arms.size(), study.seeds.size(), tasks.size(), options.out, progress.done,
                           todo.size(), options.jobs,
                           units.size() == todo.size() ? std::string()
                                                       : fmt::format(" ({} batched groups on {})", units.size(), options.device))
            << std::flush;

  const auto t0 = Clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(Clock::now() - t0).count(); };
  std::vector<Running> running;
  std::vector<const Task*> ended;  // finished or failed in this invocation
  std::size_t next = 0;
  auto print_progress = [&](bool newline) {
    long long remaining = 0, done_now = 0;
    auto count = [&](const Task& t, long long now) {
      remaining += std::max(0LL, t.expected - now);
      done_now += std::max(0LL, now - t.steps_at_start);
    };
    for (const auto* t : ended) count(*t, t->expected);
    for (const auto& r : running)
      for (const auto* t : r.unit->tasks) count(*t, recorded_steps(out / t->run->dir));
    for (std::size_t i = next; i < queue.size(); ++i)
      for (const auto* t : queue[i]->tasks) count(*t, t->steps_at_start);
    const double rate = static_cast<double>(done_now) / std::max(elapsed(), 1e-9);
    std::size_t runs_running = 0, runs_left = 0;
    for (const auto& r : running) runs_running += r.unit->tasks.size();
    for (std::size_t i = next; i < queue.size(); ++i) runs_left += queue[i]->tasks.size();
    const std::string line =
        fmt::format("[{} done, {} running, {} left{}] {} elapsed, ETA ~{}", progress.done, runs_running, runs_left,
                    progress.failed ? fmt::format(", {} FAILED", progress.failed) : "",
                    duration_text(elapsed()), done_now > 0 ? duration_text(static_cast<double>(remaining) / rate) : "?");
    if (options.interactive) std::cout << '\r' << line << "\033[K" << (newline ? "\n" : "") << std::flush;
    else std::cout << line << std::endl;
  };
  auto stopping = [&] { return options.stop_signal && options.stop_signal->load() != 0; };
  const auto report_every = std::chrono::seconds(options.interactive ? 1 : 60);
  auto next_report = Clock::now() + report_every;

  for (;;) {
    if (stopping()) {
      // Each run is asked once: it checkpoints and exits 130/143 (a second signal would stop it at once).
      for (auto& r : running)
        if (!r.asked_to_stop) {
          r.process->signal(SIGTERM);
          r.asked_to_stop = true;
        }
    }
    while (!stopping() && next < queue.size() && static_cast<int>(running.size()) < options.jobs) {
      Unit& u = *queue[next++];
      std::vector<std::string> argv = {options.program};
      if (u.args.empty()) u.args = train_args(study, *u.tasks.front(), out);  // a run of its own
      argv.insert(argv.end(), u.args.begin(), u.args.end());
      // Its own process group: a Ctrl-C reaches the study, which then asks each process to stop.
      // If the study dies, training checkpoints and stops instead of running on unsupervised.
      running.push_back({&u, std::make_unique<ChildProcess>(argv, SpawnOptions{u.log, true, true, false})});
      if (!options.interactive) {
        if (u.tasks.size() == 1)
          std::cout << fmt::format("{} {}\n", u.tasks.front()->state == RunState::kResume ? "resume" : "start", u.name);
        else
          std::cout << fmt::format("start {}: {} runs as one batched group\n", u.name, u.tasks.size());
      }
    }
    if (running.empty()) break;

    std::vector<ChildProcess*> children;
    for (auto& r : running) children.push_back(r.process.get());
    const auto wait = std::chrono::duration_cast<std::chrono::milliseconds>(next_report - Clock::now());
    const auto exited = wait_for_children(children, std::max(wait, std::chrono::milliseconds(0)), options.wake_fd);
    for (auto* child : exited) {
      const auto it = std::find_if(running.begin(), running.end(), [&](const Running& r) { return r.process.get() == child; });
      const Unit& u = *it->unit;
      const int code = *child->exit_code();
      const double took = std::chrono::duration<double>(Clock::now() - it->started).count();
      if (code == 0) {
        for (const Task* t : u.tasks) {
          ++progress.done;
          ended.push_back(t);
          if (options.interactive) std::cout << "\r\033[K";
          std::cout << fmt::format("finished {} in {}: {}\n", run_name(study, *t), duration_text(took),
                                   outcome(out / t->run->dir));
        }
      } else if (!(it->asked_to_stop && (code == 130 || code == 143))) {  // else checkpointed: the next invocation resumes it
        progress.failed += static_cast<int>(u.tasks.size());
        for (const Task* t : u.tasks) ended.push_back(t);
        if (options.interactive) std::cout << "\r\033[K";
        std::cout << fmt::format("FAILED {} (exit {}): {}; log: {}\n", u.name, code, last_line_of(u.log), u.log);
      }
      running.erase(it);
    }
    if (Clock::now() >= next_report) {
      print_progress(false);
      next_report = Clock::now() + report_every;
    }
  }
  if (stopping()) progress.stopped_by_signal = options.stop_signal->load();
  print_progress(true);
  return progress;
}

}  // namespace ddpg
