// ddpg env list | ddpg env replay: inspect the environment ports and check
// them against Gymnasium from a given internal state.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <stdexcept>
#include <unordered_set>
#include <iostream>

#include <fmt/format.h>

#include "commands.h"
#include "ddpg/envs/registry.h"
#include "ddpg/base/errors.h"

namespace ddpg::cli {

double parse_finite(const std::string& text, const std::string& what) {
  const char* begin = text.c_str();
  while (*begin == ' ' || *begin == '\t') ++begin;
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(begin, &end);
  while (end && (*end == ' ' || *end == '\t' || *end == '\r')) ++end;
  if (end == begin || *end != '\0' || errno == ERANGE)
    throw UsageError(fmt::format("{}: '{}' is not a number", what, text));
  if (!std::isfinite(v)) throw UsageError(fmt::format("{}: '{}' is not a finite number", what, text));
  return v;
}

std::vector<double> parse_finite_list(const std::string& text, const std::string& what) {
  std::vector<double> out;
  std::size_t start = 0;
  for (;;) {
    const auto comma = text.find(',', start);
    out.push_back(parse_finite(text.substr(start, comma - start), what));
    if (comma == std::string::npos) return out;
    start = comma + 1;
  }
}

// "1-10", "1,3,5", "1-3,7" -> the seeds, in order; UsageError naming the problem.
std::vector<std::uint64_t> parse_seed_list(const std::string& text, const std::string& what) {
  std::vector<std::uint64_t> seeds;
  std::unordered_set<std::uint64_t> seen;
  std::size_t start = 0;
  for (;;) {
    const auto comma = text.find(',', start);
    const std::string part = text.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    const auto dash = part.find('-');
    auto number = [&](const std::string& s) -> std::uint64_t {
      if (s.empty() || s.find_first_not_of("0123456789") != std::string::npos)
        throw UsageError(what + ": '" + text + "' is not a list like 1-10 or 1,3,5");
      try {
        return std::stoull(s);
      } catch (const std::out_of_range&) {
        throw UsageError(what + ": seed " + s + " does not fit in 64 bits");
      }
    };
    const std::uint64_t a = number(part.substr(0, dash)), b = dash == std::string::npos ? a : number(part.substr(dash + 1));
    if (b < a) throw UsageError(what + ": the range '" + part + "' runs backwards");
    if (b - a >= 100000000) throw UsageError(what + ": the range '" + part + "' has more than 100,000,000 seeds");
    for (std::uint64_t x = a;; ++x) {  // up to b inclusive, without overflowing at 2^64 - 1
      if (!seen.insert(x).second) throw UsageError(what + fmt::format(": seed {} is listed twice", x));
      seeds.push_back(x);
      if (x == b) break;
    }
    if (comma == std::string::npos) return seeds;
    start = comma + 1;
  }
}

namespace {

std::string box_text(const Box& b) {
  // Gymnasium's short form where every bound is the same: Box(-inf, inf, (17,)).
  if (b.size() > 1 && std::all_of(b.low.begin(), b.low.end(), [&](double x) { return x == b.low[0]; }) &&
      std::all_of(b.high.begin(), b.high.end(), [&](double x) { return x == b.high[0]; }))
    return fmt::format("Box({}, {}, ({},))", b.low[0], b.high[0], b.size());
  std::string lo, hi;
  for (std::size_t i = 0; i < b.size(); ++i) {
    lo += fmt::format("{}{}", i ? ", " : "", b.low[i]);
    hi += fmt::format("{}{}", i ? ", " : "", b.high[i]);
  }
  return fmt::format("Box([{}], [{}])", lo, hi);
}

int env_list() {
  for (const auto& id : registered_env_ids()) {
    const auto env = make_env(id);
    const EnvSpec& s = env->spec();
    std::string state;
    for (const auto& n : s.state_names) state += (state.empty() ? "" : ",") + n;
    std::cout << fmt::format("{}\n  observation: {}\n  action:      {}\n  max_episode_steps: {}\n  reward_threshold: {}\n"
                             "  state: {}\n  reproduces: {}\n",
                             s.id, box_text(s.observation_space), box_text(s.action_space), s.max_episode_steps,
                             s.reward_threshold ? fmt::format("{}", *s.reward_threshold) : "none", state, s.upstream);
  }
  return 0;
}

// One CSV row per step: t, the action, the observation as Gymnasium returns it, reward, the two
// flags, then the env's internal state and, for the MuJoCo tasks, the reward's terms (info).
int env_replay(const std::string& id, const std::string& state_text, long long seed, const std::string& actions_path) {
  const auto env = make_env(id);  // unknown id: invalid_argument listing the ids
  if (state_text.empty() == (seed < 0)) throw UsageError("env replay: give either --state or --seed");
  std::vector<std::vector<double>> actions;
  if (!actions_path.empty()) {
    std::ifstream in(actions_path);
    if (!in) throw UsageError("cannot read actions file '" + actions_path + "'");
    std::string line;
    for (int number = 1; std::getline(in, line); ++number) {
      if (line.find_first_not_of(" \t\r") == std::string::npos || line[line.find_first_not_of(" \t")] == '#') continue;
      const std::string where = fmt::format("{} line {}", actions_path, number);
      auto a = parse_finite_list(line, where);
      if (a.size() != env->action_size())
        throw UsageError(fmt::format("{}: expected {} action value(s), got {}", where, env->action_size(), a.size()));
      actions.push_back(std::move(a));
    }
  } else if (seed < 0) {
    throw UsageError("env replay: --state needs --actions (a file with one action per line)");
  }
  // The names of the reward's terms: those a step of a scratch copy reports.
  std::vector<std::string> terms;
  {
    const auto probe = make_env(id);
    std::vector<float> o(probe->observation_size());
    probe->reset(std::uint64_t{0}, o.data());
    const std::vector<double> zero(probe->action_size(), 0.0);
    probe->step(zero.data(), o.data());
    for (const auto& [name, value] : probe->reward_terms()) terms.push_back(name);
  }

  std::vector<float> obs(env->observation_size());
  if (seed >= 0) env->reset(static_cast<std::uint64_t>(seed), obs.data());  // the env's own seeded reset
  else env->set_state(parse_finite_list(state_text, "--state"));

  std::string header = "t";
  for (std::size_t i = 0; i < env->action_size(); ++i)
    header += env->action_size() == 1 ? ",action" : fmt::format(",action_{}", i);
  for (std::size_t i = 0; i < env->observation_size(); ++i) header += fmt::format(",obs_{}", i);
  header += ",reward,terminated,truncated";
  for (const auto& n : env->spec().state_names) header += "," + n;
  for (const auto& n : terms) header += "," + n;
  std::cout << header << "\n";
  std::vector<double> obs_out(env->observation_size());
  auto row_tail = [&] {
    std::string r;
    env->observe_double(obs_out.data());
    std::string o;
    for (double x : obs_out) o += fmt::format(",{:.17g}", x);
    for (double x : env->state()) r += fmt::format(",{:.17g}", x);
    return std::pair{o, r};
  };
  if (seed >= 0) {  // t = -1: the reset, no action, no reward
    const auto [o, st] = row_tail();
    std::cout << "-1" << std::string(env->action_size(), ',') << o << ",,," << st << std::string(terms.size(), ',') << "\n";
  }
  for (std::size_t t = 0; t < actions.size(); ++t) {
    const StepResult r = env->step(actions[t].data(), obs.data());
    std::string row = std::to_string(t);
    for (double a : actions[t]) row += fmt::format(",{:.17g}", a);
    const auto [o, st] = row_tail();
    row += o + fmt::format(",{:.17g},{},{}", r.reward, r.terminated ? 1 : 0, r.truncated ? 1 : 0) + st;
    const auto values = env->reward_terms();
    for (const auto& name : terms) {
      const auto it = std::find_if(values.begin(), values.end(), [&](const auto& v) { return v.first == name; });
      row += it == values.end() ? "," : fmt::format(",{:.17g}", it->second);
    }
    std::cout << row << "\n";
    if (r.terminated || r.truncated) break;
  }
  return 0;
}

}  // namespace

namespace {

// The seeded resets of many seeds, one row each: what Gymnasium's env.reset(seed=S) returns
// (observation) and leaves (the internal state), to hold against it.
int env_reset(const std::string& id, const std::string& seeds_text) {
  const auto env = make_env(id);
  const std::vector<std::uint64_t> seeds = parse_seed_list(seeds_text, "--seeds");
  std::string header = "seed";
  for (std::size_t i = 0; i < env->observation_size(); ++i) header += fmt::format(",obs_{}", i);
  for (const auto& n : env->spec().state_names) header += "," + n;
  std::cout << header << "\n";
  std::vector<float> obs(env->observation_size());
  std::vector<double> obs_out(env->observation_size());
  for (auto seed : seeds) {
    env->reset(seed, obs.data());
    env->observe_double(obs_out.data());
    std::string row = std::to_string(seed);
    for (double x : obs_out) row += fmt::format(",{:.17g}", x);
    for (double x : env->state()) row += fmt::format(",{:.17g}", x);
    std::cout << row << "\n";
  }
  return 0;
}

}  // namespace

std::vector<Command> add_env_commands(CLI::App& app) {
  auto* env = app.add_subcommand("env", "inspect and replay the environment ports");
  env->require_subcommand(1);
  auto* list = env->add_subcommand("list", "list the registered environments with their spaces and limits");
  auto* replay = env->add_subcommand(
      "replay", "set an internal state, apply actions from a file, print CSV (for checks against Gymnasium)");
  auto id = std::make_shared<std::string>();
  auto state = std::make_shared<std::string>();
  auto actions = std::make_shared<std::string>();
  auto seed = std::make_shared<long long>(-1);
  replay->add_option("--env", *id, "environment id")->required();
  replay->add_option("--state", *state, "internal state (ddpg env list: state), e.g. theta,thetadot or qpos...,qvel...");
  replay->add_option("--seed", *seed, "start from the env's own reset with this seed (first row: t = -1, the reset)")
      ->check(kNonNegative);
  replay->add_option("--actions", *actions, "file with one action per line (components comma-separated)");
  auto* reset = env->add_subcommand("reset", "the env's seeded resets, one CSV row per seed: observation and state");
  auto reset_id = std::make_shared<std::string>();
  auto seeds = std::make_shared<std::string>();
  reset->add_option("--env", *reset_id, "environment id")->required();
  reset->add_option("--seeds", *seeds, "the seeds: 0-49, 1,3,5")->required();
  return {{list, env_list},
          {replay, [=] { return env_replay(*id, *state, *seed, *actions); }},
          {reset, [=] { return env_reset(*reset_id, *seeds); }}};
}

}  // namespace ddpg::cli
