// `ddpg study`: parsing a study file into runs, and running them as child
// `ddpg train` processes, N at a time. The statistics are in study_report.cpp.
#include "ddpg/study.h"

#include <fcntl.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <toml++/toml.h>

#include "ddpg/checkpoint.h"
#include "ddpg/envs/registry.h"
#include "ddpg/errors.h"
#include "ddpg/run_files.h"

namespace ddpg {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

std::string toml_text(const toml::table& t) {
  std::ostringstream os;
  os << toml::toml_formatter{t};
  return os.str();
}

// An axis value as part of a directory name: true, 0.99, ou, 256-64.
std::string label(const toml::node& value) {
  std::string s;
  if (const auto* str = value.as_string()) {
    s = str->get();
  } else {
    toml::table t;
    t.insert("v", value);
    s = toml_text(t).substr(4);  // drop "v = "
  }
  std::string out;
  for (char c : s) {
    if (std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '_') out += c;
    else if ((c == ',' || c == ' ') && !out.empty() && out.back() != '-') out += '-';
  }
  if (!out.empty() && out.back() == '-') out.pop_back();  // "[ 8, 4 ]" -> 8-4
  return out;
}

// The values of one grid key: an array lists them, anything else is one value,
// and so is a list of integers for a list-valued key (actor_hidden = [256, 64];
// [[256, 64], [400, 300]] is an axis of two).
std::vector<const toml::node*> axis_values(const std::string& key, const toml::node& node, const std::string& where) {
  std::vector<const toml::node*> values;
  const auto* arr = node.as_array();
  if (arr && !(is_list_key(key) && arr->is_homogeneous<std::int64_t>())) {
    for (const auto& v : *arr) values.push_back(&v);
    if (values.empty()) throw UsageError(where + " is an empty list");
  } else {
    values.push_back(&node);
  }
  return values;
}

long long expected_steps(const Config& c) {
  return static_cast<long long>(c.warmup_episodes + c.episodes) * make_env(c.env)->spec().max_episode_steps;
}

}  // namespace

double success_threshold(const std::string& env) {
  if (env == "Pendulum-v1") return -200;
  if (env == "MountainCarContinuous-v0") return 90;
  throw UsageError("no success threshold for environment '" + env + "'");
}

Study parse_study(const std::string& text, const std::string& source) {
  toml::table t;
  try {
    t = toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    throw UsageError(fmt::format("{} line {}: {}", source, e.source().begin.line, e.description()));
  }
  for (const auto& [key, node] : t) {
    const std::string k(key.str());
    if (k != "name" && k != "seeds" && k != "set" && k != "grid")
      throw UsageError(fmt::format("{}: unknown key '{}' (a study has name, seeds, [set] and [[grid]])", source, k));
  }
  Study study;
  study.text = text;
  study.name = t["name"].value_or(std::string("study"));
  if (study.name.empty() || study.name.find('/') != std::string::npos)
    throw UsageError(source + ": key 'name' must be a non-empty name without '/'");

  const toml::array* seeds = t["seeds"].as_array();
  if (!seeds || seeds->empty()) throw UsageError(source + ": key 'seeds' must be a non-empty list of integers");
  std::set<std::uint64_t> seen;
  for (const auto& s : *seeds) {
    const auto v = s.value<std::int64_t>();
    if (!s.is_integer() || !v || *v < 0) throw UsageError(source + ": key 'seeds' must list non-negative integers");
    if (!seen.insert(static_cast<std::uint64_t>(*v)).second)
      throw UsageError(fmt::format("{}: key 'seeds' lists {} twice", source, *v));
    study.seeds.push_back(static_cast<std::uint64_t>(*v));
  }

  toml::table common;
  if (t.contains("set")) {
    if (!t["set"].is_table()) throw UsageError(source + ": 'set' must be a table of config keys");
    common = *t["set"].as_table();
    if (common.contains("seed")) throw UsageError(source + ": 'seed' cannot be set (the study's 'seeds' list sets it)");
  }
  const toml::array* grids = t["grid"].as_array();
  if (!grids || grids->empty() || !grids->is_array_of_tables())
    throw UsageError(source + ": a study needs at least one [[grid]] table");

  std::set<std::string> arm_names;
  for (std::size_t g = 0; g < grids->size(); ++g) {
    const toml::table& grid = *grids->get(g)->as_table();
    const std::string where = fmt::format("{} [[grid]] {}", source, g + 1);
    // Axes: env first, noise second, then the other keys in file (alphabetical) order.
    std::vector<std::string> keys;
    for (const auto& [key, node] : grid) keys.emplace_back(key.str());
    std::stable_sort(keys.begin(), keys.end(), [](const std::string& a, const std::string& b) {
      auto rank = [](const std::string& k) { return k == "env" ? 0 : k == "noise" ? 1 : 2; };
      return rank(a) < rank(b);
    });
    std::vector<std::vector<const toml::node*>> values;
    for (const auto& key : keys) {
      if (key == "seed") throw UsageError(where + ": 'seed' cannot be a grid key (the study's 'seeds' list sets it)");
      values.push_back(axis_values(key, *grid.get(key), where + " key '" + key + "'"));
    }
    // Every combination, the first axis outermost (an odometer over `pick`).
    std::vector<std::size_t> pick(keys.size(), 0);
    for (;;) {
      toml::table merged = common;
      StudyArm arm;
      std::string suffix;
      for (std::size_t i = 0; i < keys.size(); ++i) {
        const toml::node& v = *values[i][pick[i]];
        merged.insert_or_assign(keys[i], v);
        arm.axes.emplace_back(keys[i], label(v));
        if (keys[i] != "env" && keys[i] != "noise" && values[i].size() > 1) suffix += "_" + keys[i] + "-" + label(v);
      }
      Config config = report_preset();
      apply_toml(config, toml_text(merged), where);
      config.seed = study.seeds.front();
      const std::string name = config.env + "_" + config.noise + suffix;
      validate(config, where + " arm " + name);
      if (config.test_episodes < 1)
        throw UsageError(fmt::format("{} arm {}: key 'test_episodes' must be at least 1 in a study (its statistics "
                                     "are over the final noise-free test returns)",
                                     where, name));
      if (!arm_names.insert(name).second)
        throw UsageError(fmt::format("{}: arm '{}' appears twice in the study", where, name));
      arm.name = name;
      arm.config = config;
      arm.success_threshold = success_threshold(config.env);
      study.arms.push_back(arm);

      std::size_t i = keys.size();
      while (i > 0 && ++pick[i - 1] == values[i - 1].size()) pick[--i] = 0;
      if (i == 0) break;
    }
  }
  for (std::size_t a = 0; a < study.arms.size(); ++a)
    for (auto seed : study.seeds) {
      StudyRun run;
      run.arm = static_cast<int>(a);
      run.seed = seed;
      run.config = study.arms[a].config;
      run.config.seed = seed;
      run.dir = fmt::format("runs/{}/seed{}", study.arms[a].name, seed);
      study.runs.push_back(run);
    }
  return study;
}

Study load_study(const std::string& path) {
  std::string text;
  try {
    text = read_text_file(path);
  } catch (const Error& e) {
    throw UsageError(std::string("study file: ") + e.what());
  }
  return parse_study(text, path);
}

namespace {

enum class RunState { kDone, kResume, kStart };

struct Job {
  const StudyRun* run = nullptr;
  RunState state = RunState::kStart;
  std::vector<std::string> resume_sets;  // --set key=value for keys a resume may change
  long long expected = 0;                // env steps when finished (upper bound)
  long long steps_at_start = 0;          // env steps already done before this invocation
  pid_t pid = -1;
  Clock::time_point started;
  bool signalled = false;
};

// Env steps a run directory has recorded: the last row of episodes.csv.
long long recorded_steps(const fs::path& dir) {
  std::ifstream in(dir / "episodes.csv");
  std::string line, last;
  std::getline(in, line);  // header
  while (std::getline(in, line))
    if (!line.empty()) last = line;
  if (last.empty()) return 0;
  const auto comma = last.find(',');
  try {
    return std::stoll(last.substr(comma + 1));
  } catch (...) {
    return 0;
  }
}

// Where one run stands, and what re-running the study must do with it.
Job plan(const StudyRun& run, const fs::path& out) {
  Job job;
  job.run = &run;
  job.expected = expected_steps(run.config);
  const fs::path dir = out / run.dir;
  std::error_code ec;
  const bool finished = fs::exists(dir / "summary.json", ec);
  const bool resumable = fs::exists(dir / "config.toml", ec) &&
                         find_latest_checkpoint((dir / "checkpoints").string()).latest.has_value();
  if (!finished && !resumable) return job;  // never started, or stopped before its first checkpoint
  const Config existing = load_config_file((dir / "config.toml").string());
  for (const auto& key : differing_keys(existing, run.config)) {
    if (!resume_may_change(key))
      throw UsageError(fmt::format("{}: the study now sets a different '{}' than the run was started with; "
                                   "use another --out for a changed study",
                                   dir.string(), key));
    job.resume_sets.push_back(key + "=" + value_text(run.config, key));
  }
  if (finished && existing.episodes > run.config.episodes)
    throw UsageError(fmt::format("{}: finished {} episodes, more than the study's {}; use another --out",
                                 dir.string(), existing.episodes, run.config.episodes));
  job.steps_at_start = recorded_steps(dir);
  job.state = finished && job.resume_sets.empty() ? RunState::kDone : RunState::kResume;
  return job;
}

// fork + exec `program train ...` with output to `log`. Everything the child
// needs is prepared before fork, so the child only calls async-signal-safe functions.
pid_t launch(const std::string& program, const std::vector<std::string>& args, const std::string& log) {
  std::vector<std::string> all = {program};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd < 0) throw Error("cannot write " + log + ": " + std::strerror(errno));
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(fd);
    throw Error(std::string("cannot start a training process: ") + std::strerror(errno));
  }
  if (pid == 0) {
    // Its own process group: a Ctrl-C reaches the study, which then asks
    // each run once to checkpoint (a second signal would stop a run at once).
    ::setpgid(0, 0);
    // If the study dies, the run checkpoints and stops instead of running on unsupervised.
    ::prctl(PR_SET_PDEATHSIG, SIGTERM);
    if (::getppid() != parent) ::_exit(143);
    ::dup2(fd, STDOUT_FILENO);
    ::dup2(fd, STDERR_FILENO);
    ::execv(argv[0], argv.data());
    const char msg[] = "ddpg study: cannot execute the ddpg program\n";
    (void)!::write(STDERR_FILENO, msg, sizeof msg - 1);
    ::_exit(127);
  }
  ::close(fd);
  return pid;
}

std::string last_line_of(const std::string& path) {
  std::ifstream in(path);
  std::string line, last;
  while (std::getline(in, line))
    if (line.find_first_not_of(" \r\t") != std::string::npos) last = line;
  const auto cr = last.rfind('\r');
  return cr == std::string::npos ? last : last.substr(cr + 1);
}

// "final test return -152.1 (60400 env steps)" from a finished run's summary.json.
std::string outcome(const fs::path& dir) {
  try {
    const auto s = nlohmann::json::parse(read_text_file((dir / "summary.json").string()));
    return fmt::format("final test return {:.1f} ({} env steps)", s.at("final_test_mean").get<double>(),
                       s.at("total_steps").get<long long>());
  } catch (const std::exception& e) {
    return std::string("no summary: ") + e.what();
  }
}

}  // namespace

StudyProgress run_study(const Study& study, const StudyOptions& options) {
  const fs::path out(options.out);
  std::error_code ec;
  fs::create_directories(out / "logs", ec);
  fs::create_directories(out / "configs", ec);
  if (ec) throw Error("cannot create study directory '" + options.out + "': " + ec.message());
  const DirectoryLock lock(options.out, "study directory");

  std::vector<Job> jobs;
  for (const auto& run : study.runs) jobs.push_back(plan(run, out));
  write_text_file((out / "study.toml").string(), study.text);
  // Longest runs first: with N at a time, the last ones to finish are short.
  std::vector<Job*> queue;
  for (auto& j : jobs)
    if (j.state != RunState::kDone) queue.push_back(&j);
  std::stable_sort(queue.begin(), queue.end(),
                   [](const Job* a, const Job* b) { return a->expected - a->steps_at_start > b->expected - b->steps_at_start; });

  StudyProgress progress;
  progress.done = static_cast<int>(jobs.size() - queue.size());
  std::cout << fmt::format("study '{}': {} arms x {} seeds = {} runs in {}; {} finished already, {} to run, {} at a time\n",
                           study.name, study.arms.size(), study.seeds.size(), jobs.size(), options.out, progress.done,
                           queue.size(), options.jobs)
            << std::flush;

  const auto t0 = Clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(Clock::now() - t0).count(); };
  std::vector<Job*> running;
  std::size_t next = 0;
  auto log_path = [&](const Job& j) {
    return (out / "logs" / (study.arms[j.run->arm].name + fmt::format("_seed{}.log", j.run->seed))).string();
  };
  auto print_progress = [&](bool newline) {
    long long remaining = 0, done_now = 0;
    for (const auto* j : queue) {
      const bool over = j->pid == 0;  // finished or failed
      const long long now = over ? j->expected : j->pid > 0 ? recorded_steps(out / j->run->dir) : j->steps_at_start;
      remaining += std::max(0LL, j->expected - now);
      done_now += std::max(0LL, now - j->steps_at_start);
    }
    const double rate = done_now / std::max(elapsed(), 1e-9);
    const std::string line =
        fmt::format("[{} done, {} running, {} left{}] {} elapsed, ETA ~{}", progress.done, running.size(),
                    queue.size() - next, progress.failed ? fmt::format(", {} FAILED", progress.failed) : "",
                    duration_text(elapsed()), done_now > 0 ? duration_text(remaining / rate) : std::string("?"));
    if (options.interactive) std::cout << '\r' << line << "\033[K" << (newline ? "\n" : "") << std::flush;
    else std::cout << line << std::endl;
  };

  auto last_report = Clock::now();
  while (next < queue.size() || !running.empty()) {
    const bool stopping = options.stop_signal && options.stop_signal->load() != 0;
    if (stopping && running.empty()) break;
    if (stopping) {
      for (auto* j : running)
        if (!j->signalled) {
          ::kill(j->pid, SIGTERM);
          j->signalled = true;
        }
    }
    while (!stopping && next < queue.size() && static_cast<int>(running.size()) < options.jobs) {
      Job& j = *queue[next++];
      const std::string dir = (out / j.run->dir).string();
      std::vector<std::string> args;
      if (j.state == RunState::kResume) {
        args = {"train", "--resume", dir};
        for (const auto& s : j.resume_sets) args.insert(args.end(), {"--set", s});
      } else {
        if (fs::exists(dir, ec)) {
          { const DirectoryLock in_use(dir, "run directory"); }  // refuses if a process still writes it
          remove_tree(dir);  // a start that never reached a checkpoint
        }
        const std::string config =
            (out / "configs" / (study.arms[j.run->arm].name + fmt::format("_seed{}.toml", j.run->seed))).string();
        write_text_file(config, to_toml(j.run->config));
        args = {"train", "--config", config, "--out", dir};
      }
      j.pid = launch(options.program, args, log_path(j));
      j.started = Clock::now();
      running.push_back(&j);
      if (!options.interactive)
        std::cout << fmt::format("{} {} seed {}\n", j.state == RunState::kResume ? "resume" : "start",
                                 study.arms[j.run->arm].name, j.run->seed);
    }
    int status = 0;
    const pid_t pid = ::waitpid(-1, &status, WNOHANG);
    if (pid > 0) {
      for (auto it = running.begin(); it != running.end(); ++it) {
        Job& j = **it;
        if (j.pid != pid) continue;
        const int code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        const std::string name = fmt::format("{} seed {}", study.arms[j.run->arm].name, j.run->seed);
        const double took = std::chrono::duration<double>(Clock::now() - j.started).count();
        if (code == 0) {
          j.pid = 0;
          ++progress.done;
          if (options.interactive) std::cout << "\r\033[K";
          std::cout << fmt::format("finished {} in {}: {}\n", name, duration_text(took), outcome(out / j.run->dir));
        } else if (j.signalled && (code == 130 || code == 143)) {
          j.pid = -1;  // checkpointed: the next invocation resumes it
        } else {
          j.pid = 0;
          ++progress.failed;
          if (options.interactive) std::cout << "\r\033[K";
          std::cout << fmt::format("FAILED {} (exit {}): {}; log: {}\n", name, code, last_line_of(log_path(j)),
                                   log_path(j));
        }
        running.erase(it);
        break;
      }
      continue;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    const double since = std::chrono::duration<double>(Clock::now() - last_report).count();
    if (options.interactive ? since >= 1 : since >= 60) {
      print_progress(false);
      last_report = Clock::now();
    }
  }
  if (options.stop_signal && options.stop_signal->load() != 0) progress.stopped_by_signal = options.stop_signal->load();
  print_progress(true);
  return progress;
}

}  // namespace ddpg
