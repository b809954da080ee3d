// ddpg eval | ddpg export: run and make TorchScript policies.
#include <cmath>
#include <filesystem>
#include <iostream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "commands.h"
#include "ddpg/policy/action_map.h"
#include "ddpg/train/build_info.h"
#include "ddpg/base/config.h"
#include "ddpg/agent/agent_state.h"
#include "ddpg/envs/registry.h"
#include "ddpg/base/errors.h"
#include "ddpg/policy/policy.h"
#include "ddpg/base/run_files.h"
#include "ddpg/base/statistics.h"
#include "ddpg/policy/rollout.h"
#include "ddpg/train/run_directory.h"
#include "ddpg/base/seeding.h"
#include "ddpg/train/trainer.h"

namespace ddpg::cli {
namespace {

struct EvalArgs {
  std::string policy, env, csv, device = "cpu";
  int episodes = 10;
  long long seed = -1;
};

int run_eval(const EvalArgs& args) {
  const torch::Device device = resolve_device(args.device);
  configure_runtime(1);
  Policy policy = Policy::load(args.policy, device);
  const PolicyMetadata& meta = policy.metadata();
  const std::string id = args.env.empty() ? meta.env_id : args.env;
  auto env = make_env(id);
  policy.check_env(env->spec());
  // Default: the run's own seed, so the first episodes repeat its final test.
  const std::uint64_t seed = args.seed >= 0 ? static_cast<std::uint64_t>(args.seed) : meta.seed;

  std::unique_ptr<CsvWriter> csv;
  if (!args.csv.empty()) csv = std::make_unique<CsvWriter>(args.csv, std::vector<std::string>{"episode", "return", "length", "terminated"});
  std::cout << fmt::format("policy {} ({} preset, trained {} episodes / {} steps, seed {})\nenv {}, {} noise-free episodes, seed {}\n",
                           args.policy, meta.preset, meta.training_episodes, meta.training_steps, meta.seed, id,
                           args.episodes, seed);
  // The policy file's forward(), as a C++ controller would call it.
  std::vector<float> observation(env->observation_size());
  const ActionFn act = [&](const float* s, double* env_action) {
    observation.assign(s, s + observation.size());
    const std::vector<double> a = policy.act(observation);
    std::copy(a.begin(), a.end(), env_action);
  };
  std::vector<double> returns;
  for (int i = 0; i < args.episodes; ++i) {
    const EpisodeResult e = rollout(*env, test_episode_seed(seed, i), act);
    returns.push_back(e.total_reward);
    std::cout << fmt::format("episode {:3d}  return {:10.4f}  length {}\n", i, e.total_reward, e.length);
    if (csv)
      csv->row({std::to_string(i), format_number(e.total_reward), std::to_string(e.length), e.reached_terminal ? "1" : "0"});
  }
  if (!returns.empty()) {
    const Summary s = summarize(returns);
    std::cout << fmt::format("mean {:.4f}  std {:.4f}  min {:.4f}  max {:.4f}\n", s.mean, s.std, s.min, s.max);
  }
  return 0;
}

struct ExportArgs {
  std::string run, out;
  bool best = false;
};

int run_export(const ExportArgs& args) {
  namespace fs = std::filesystem;
  const fs::path dir(args.run);
  if (!fs::exists(dir / "config.toml")) throw Error(fmt::format("'{}' is not a run directory (no config.toml)", args.run));
  const std::string networks = args.best ? "agent_best.pt" : "agent.pt";
  if (!fs::exists(dir / networks))
    throw Error(args.best ? fmt::format("'{}' has no agent_best.pt (train with keep_best = true)", args.run)
                          : fmt::format("'{}' is not a run directory (no agent.pt)", args.run));
  const Config config = load_config_file((dir / "config.toml").string());
  auto env = make_env(config.env);
  const auto agent = blank_state(config, static_cast<std::int64_t>(env->observation_size()),
                                 static_cast<std::int64_t>(env->action_size()), torch::kCPU);
  agent->load((dir / networks).string());
  // A run stopped before its end has no summary yet: the policy says 0 steps, as it was exported mid-run.
  std::int64_t steps = 0;
  int episodes = 0;
  double final_return = 0;
  if (fs::exists(dir / "summary.json")) {
    const RunSummary s = read_run_summary(args.run);
    steps = s.total_steps;
    episodes = s.episodes;
    final_return = s.final_test_mean;
    if (args.best && s.best_after_episode >= 0) {
      steps = s.best_total_steps;
      episodes = s.best_after_episode + 1;
      final_return = s.best_test_mean;
    }
  }
  const PolicyMetadata meta = policy_metadata(config, env->spec(), steps, episodes, final_return);
  const std::string out = args.out.empty() ? (dir / (args.best ? "actor_best.pt" : "actor.pt")).string() : args.out;
  export_actor(agent->actor(), ActionMap(env->spec().action_space, config.scale_actions, config.clip_actions), meta, out);
  std::cout << "wrote " << out << "\n";
  return 0;
}

}  // namespace

std::vector<Command> add_policy_commands(CLI::App& app) {
  auto* eval = app.add_subcommand("eval", "run noise-free episodes of an exported policy (actor.pt)");
  auto e = std::make_shared<EvalArgs>();
  eval->add_option("--policy", e->policy, "TorchScript policy file (a run's actor.pt)")->required();
  eval->add_option("--env", e->env, "environment id (default: the policy's)");
  eval->add_option("--episodes", e->episodes, "episodes to run")->check(kPositive);
  eval->add_option("--seed", e->seed, "seed of the episode starts (default: the run's seed)")->check(kNonNegative);
  eval->add_option("--csv", e->csv, "also write per-episode rows to this CSV file");
  eval->add_option("--device", e->device, "cpu, cuda, cuda:N or auto");

  auto* exp = app.add_subcommand("export", "write actor.pt (TorchScript) from a run directory's saved networks");
  auto x = std::make_shared<ExportArgs>();
  exp->add_option("--run", x->run, "run directory")->required();
  exp->add_option("--out", x->out, "output file (default RUN/actor.pt, with --best RUN/actor_best.pt)");
  exp->add_flag("--best", x->best, "the policy of the best test mean (agent_best.pt, kept with keep_best = true)");
  return {{eval, [e] { return run_eval(*e); }}, {exp, [x] { return run_export(*x); }}};
}

}  // namespace ddpg::cli
