// ddpg env list | ddpg env replay: inspect the environment ports and check
// them against Gymnasium from a given internal state.
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iostream>

#include <fmt/format.h>

#include "commands.h"
#include "ddpg/envs/registry.h"
#include "ddpg/errors.h"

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

namespace {

std::string box_text(const Box& b) {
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

int env_replay(const std::string& id, const std::string& state_text, const std::string& actions_path) {
  const auto env = make_env(id);  // unknown id: invalid_argument listing the ids
  const std::vector<double> state = parse_finite_list(state_text, "--state");
  env->set_state(state);

  std::ifstream in(actions_path);
  if (!in) throw UsageError("cannot read actions file '" + actions_path + "'");
  std::vector<std::vector<double>> actions;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (line.find_first_not_of(" \t\r") == std::string::npos || line[line.find_first_not_of(" \t")] == '#') continue;
    const std::string where = fmt::format("{} line {}", actions_path, number);
    auto a = parse_finite_list(line, where);
    if (a.size() != env->action_size())
      throw UsageError(fmt::format("{}: expected {} action value(s), got {}", where, env->action_size(), a.size()));
    actions.push_back(std::move(a));
  }

  std::string header = "t";
  for (std::size_t i = 0; i < env->action_size(); ++i)
    header += env->action_size() == 1 ? ",action" : fmt::format(",action_{}", i);
  for (std::size_t i = 0; i < env->observation_size(); ++i) header += fmt::format(",obs_{}", i);
  std::cout << header << ",reward,terminated,truncated\n";
  std::vector<float> obs(env->observation_size());
  for (std::size_t t = 0; t < actions.size(); ++t) {
    const StepResult r = env->step(actions[t].data(), obs.data());
    std::string row = std::to_string(t);
    for (double a : actions[t]) row += fmt::format(",{:.17g}", a);
    for (float o : obs) row += fmt::format(",{:.17g}", static_cast<double>(o));
    row += fmt::format(",{:.17g},{},{}\n", r.reward, r.terminated ? 1 : 0, r.truncated ? 1 : 0);
    std::cout << row;
    if (r.terminated || r.truncated) break;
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
  replay->add_option("--env", *id, "environment id")->required();
  replay->add_option("--state", *state, "internal state, e.g. theta,thetadot or position,velocity")->required();
  replay->add_option("--actions", *actions, "file with one action per line (components comma-separated)")->required();
  return {{list, env_list}, {replay, [=] { return env_replay(*id, *state, *actions); }}};
}

}  // namespace ddpg::cli
