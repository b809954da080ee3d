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

#include "ddpg/checkpoint.h"
#include "ddpg/envs/registry.h"
#include "ddpg/errors.h"
#include "ddpg/process.h"
#include "ddpg/run_directory.h"
#include "ddpg/run_files.h"
#include "ddpg/study.h"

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

// A task's training process while it runs.
struct Running {
  Task* task;
  std::unique_ptr<ChildProcess> process;
  Clock::time_point started = Clock::now();
  bool asked_to_stop = false;
};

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
  // Longest runs first: with N at a time, the last ones to finish are short.
  std::vector<Task*> queue;
  for (auto& t : tasks)
    if (t.state != RunState::kDone) queue.push_back(&t);
  std::stable_sort(queue.begin(), queue.end(), [](const Task* a, const Task* b) {
    return a->expected - a->steps_at_start > b->expected - b->steps_at_start;
  });

  StudyProgress progress;
  progress.done = static_cast<int>(tasks.size() - queue.size());
  std::cout << fmt::format("study '{}': {} arms x {} seeds = {} runs in {}; {} finished already, {} to run, {} at a time\n",
                           study.name, study.arms.size(), study.seeds.size(), tasks.size(), options.out, progress.done,
                           queue.size(), options.jobs)
            << std::flush;

  const auto t0 = Clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(Clock::now() - t0).count(); };
  auto log_path = [&](const Task& t) { return (out / "logs" / (file_stem(study, t) + ".log")).string(); };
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
    for (const auto& r : running) count(*r.task, recorded_steps(out / r.task->run->dir));
    for (std::size_t i = next; i < queue.size(); ++i) count(*queue[i], queue[i]->steps_at_start);
    const double rate = static_cast<double>(done_now) / std::max(elapsed(), 1e-9);
    const std::string line =
        fmt::format("[{} done, {} running, {} left{}] {} elapsed, ETA ~{}", progress.done, running.size(),
                    queue.size() - next, progress.failed ? fmt::format(", {} FAILED", progress.failed) : "",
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
      Task& t = *queue[next++];
      std::vector<std::string> argv = {options.program};
      for (auto& a : train_args(study, t, out)) argv.push_back(std::move(a));
      // Its own process group: a Ctrl-C reaches the study, which then asks each run to stop.
      // If the study dies, the run checkpoints and stops instead of running on unsupervised.
      running.push_back({&t, std::make_unique<ChildProcess>(argv, SpawnOptions{log_path(t), true, true, false})});
      if (!options.interactive)
        std::cout << fmt::format("{} {}\n", t.state == RunState::kResume ? "resume" : "start", run_name(study, t));
    }
    if (running.empty()) break;

    std::vector<ChildProcess*> children;
    for (auto& r : running) children.push_back(r.process.get());
    const auto wait = std::chrono::duration_cast<std::chrono::milliseconds>(next_report - Clock::now());
    const auto exited = wait_for_children(children, std::max(wait, std::chrono::milliseconds(0)), options.wake_fd);
    for (auto* child : exited) {
      const auto it = std::find_if(running.begin(), running.end(), [&](const Running& r) { return r.process.get() == child; });
      const Task& t = *it->task;
      const int code = *child->exit_code();
      const double took = std::chrono::duration<double>(Clock::now() - it->started).count();
      if (code == 0) {
        ++progress.done;
        ended.push_back(&t);
        if (options.interactive) std::cout << "\r\033[K";
        std::cout << fmt::format("finished {} in {}: {}\n", run_name(study, t), duration_text(took), outcome(out / t.run->dir));
      } else if (!(it->asked_to_stop && (code == 130 || code == 143))) {  // else checkpointed: the next invocation resumes it
        ++progress.failed;
        ended.push_back(&t);
        if (options.interactive) std::cout << "\r\033[K";
        std::cout << fmt::format("FAILED {} (exit {}): {}; log: {}\n", run_name(study, t), code, last_line_of(log_path(t)),
                                 log_path(t));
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
