#include "ddpg/trainer.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "ddpg/action_map.h"
#include "ddpg/build_info.h"
#include "ddpg/ddpg.h"
#include "ddpg/envs/registry.h"
#include "ddpg/errors.h"
#include "ddpg/exploration.h"
#include "ddpg/policy.h"
#include "ddpg/replay_buffer.h"
#include "ddpg/run_files.h"

namespace ddpg {
namespace {

// Independent random streams, all derived from config.seed.
enum Stream : std::uint64_t { kTorchInit = 1, kTrainEnv, kWarmup, kNoise, kSampling, kTestEnv };

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::string duration_text(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  const long t = std::lround(s);
  return t >= 3600 ? fmt::format("{}h{:02}m", t / 3600, t / 60 % 60) : fmt::format("{}m{:02}s", t / 60, t % 60);
}

void check_finite(double value, const char* what, int episode, long long step) {
  if (!std::isfinite(value))
    throw Error(fmt::format("training stopped: {} became {} in episode {} (env step {})", what, value, episode, step));
}

}  // namespace

std::uint64_t test_episode_seed(std::uint64_t run_seed, int i) {
  return derive_seed(derive_seed(run_seed, kTestEnv), static_cast<std::uint64_t>(i));
}

EpisodeResult run_test_episode(DDPG& agent, const ActionMap& actions, Env& env, std::uint64_t seed) {
  const std::size_t n_obs = env.observation_size(), n_act = env.action_size();
  std::vector<float> s(n_obs), mu(n_act), a(n_act);
  std::vector<double> env_a(n_act);
  EpisodeResult result;
  env.reset(seed, s.data());
  for (;;) {
    agent.act(s.data(), mu.data());
    actions.exploit(mu.data(), a.data());
    actions.to_env(a.data(), env_a.data());
    const StepResult r = env.step(env_a.data(), s.data());
    result.total_reward += r.reward;
    ++result.length;
    if (r.terminated) result.reached_terminal = true;
    if (r.terminated || r.truncated) return result;
  }
}

TrainResult train(const Config& config, const std::string& run_dir, const TrainOptions& options) {
  validate(config, "config");
  configure_runtime(config.threads);
  const torch::Device device = resolve_device(config.device);
  create_run_directory(run_dir);
  const std::filesystem::path dir(run_dir);
  write_text_file((dir / "config.toml").string(), to_toml(config));

  // Randomly initialize critic Q and actor mu; targets as copies; replay R.
  torch::manual_seed(derive_seed(config.seed, kTorchInit));
  auto env = make_env(config.env);
  auto test_env = make_env(config.env);  // a separate instance, as the reference's testenv
  const auto n_obs = static_cast<std::int64_t>(env->observation_size());
  const auto n_act = static_cast<std::int64_t>(env->action_size());
  const ActionMap actions(env->spec().action_space, config.scale_actions, config.clip_actions);
  DDPG agent(config, n_obs, n_act, device);
  ReplayBuffer replay(config.buffer_size, n_obs, n_act, device);
  const auto noise = make_noise(config, static_cast<std::size_t>(n_act));
  const EpsilonSchedule eps_schedule{config.eps_start, config.eps_decay, config.eps_min};
  Rng warmup_rng(derive_seed(config.seed, kWarmup));
  Rng noise_rng(derive_seed(config.seed, kNoise));
  Rng sampling_rng(derive_seed(config.seed, kSampling));

  CsvWriter episodes_csv((dir / "episodes.csv").string(),
                         {"episode", "total_steps", "return", "length", "eps", "critic_loss", "actor_loss",
                          "mean_q", "updates", "wall_s"});
  CsvWriter eval_csv((dir / "eval.csv").string(),
                     {"after_episode", "total_steps", "test_episode", "return", "length", "terminated"});

  std::vector<float> s(n_obs), s2(n_obs), mu(n_act), a(n_act);
  std::vector<double> env_a(n_act), n(n_act);
  long long total_steps = 0;
  bool seeded = false;  // the first reset seeds the training env; later ones continue its stream
  auto reset_env = [&] {
    env->reset(seeded ? std::nullopt : std::optional<std::uint64_t>(derive_seed(config.seed, kTrainEnv)), s.data());
    seeded = true;
  };
  const auto t0 = Clock::now();

  // Warm-up (report sec. 3.3): whole episodes of uniform random actions,
  // stored in R, no updates.
  for (int w = 0; w < config.warmup_episodes; ++w) {
    reset_env();
    for (;;) {
      for (std::int64_t i = 0; i < n_act; ++i)
        env_a[i] = warmup_rng.uniform(env->spec().action_space.low[i], env->spec().action_space.high[i]);
      actions.from_env(env_a.data(), a.data());
      const StepResult r = env->step(env_a.data(), s2.data());
      replay.add(s.data(), a.data(), r.reward, s2.data(), r.terminated);
      ++total_steps;
      s.swap(s2);
      if (r.terminated || r.truncated) break;
    }
  }

  const long long warmup_steps = total_steps;
  const auto t_train = Clock::now();
  std::vector<double> final_returns;
  auto evaluate = [&](int after_episode) {
    final_returns.clear();
    for (int i = 0; i < config.test_episodes; ++i) {
      const EpisodeResult e = run_test_episode(agent, actions, *test_env, test_episode_seed(config.seed, i));
      eval_csv.row({std::to_string(after_episode), std::to_string(total_steps), std::to_string(i),
                    format_number(e.total_reward), std::to_string(e.length), e.reached_terminal ? "1" : "0"});
      final_returns.push_back(e.total_reward);
    }
  };

  double last_return = 0;
  for (int k = 0; k < config.episodes; ++k) {
    // Initialize the random process N; receive the initial observation s_1.
    const double eps = eps_schedule(k);
    noise->on_episode_start();
    reset_env();
    double episode_return = 0;
    int length = 0;
    for (;;) {
      // Select a_t = mu(s_t) + eps_k N_t
      agent.act(s.data(), mu.data());
      noise->sample(noise_rng, n.data());
      actions.explore(mu.data(), n.data(), eps, a.data());
      actions.to_env(a.data(), env_a.data());
      // Execute a_t, observe r_t and s_{t+1}
      const StepResult r = env->step(env_a.data(), s2.data());
      // Store (s_t, a_t, r_t, s_{t+1}) in R
      replay.add(s.data(), a.data(), r.reward, s2.data(), r.terminated);
      ++total_steps;
      // Sample a minibatch; update critic, actor and targets
      if (replay.size() >= config.batch_size) agent.update(replay.sample(config.batch_size, sampling_rng));
      episode_return += r.reward;
      ++length;
      s.swap(s2);
      if (r.terminated || r.truncated) break;
    }

    const UpdateStats stats = agent.take_update_stats();
    check_finite(episode_return, "the episode return", k, total_steps);
    if (stats.updates > 0) {
      check_finite(stats.critic_loss, "the critic loss", k, total_steps);
      check_finite(stats.actor_loss, "the actor loss", k, total_steps);
    }
    const double nan = std::nan("");
    episodes_csv.row({std::to_string(k), std::to_string(total_steps), format_number(episode_return),
                      std::to_string(length), format_number(eps),
                      format_number(stats.updates ? stats.critic_loss : nan),
                      format_number(stats.updates ? stats.actor_loss : nan),
                      format_number(stats.updates ? stats.mean_q : nan), std::to_string(stats.updates),
                      fmt::format("{:.3f}", seconds_since(t0))});
    last_return = episode_return;

    const bool last = k + 1 == config.episodes;
    if (config.test_episodes > 0 && (last || (config.test_every > 0 && (k + 1) % config.test_every == 0)))
      evaluate(k);

    if (options.interactive || (options.log_every > 0 && ((k + 1) % options.log_every == 0 || last))) {
      const double elapsed = seconds_since(t_train);
      const double rate = static_cast<double>(total_steps - warmup_steps) / std::max(elapsed, 1e-9);
      const double eta = elapsed / (k + 1) * (config.episodes - k - 1);
      const std::string line = fmt::format("episode {}/{}  return {:9.2f}  eps {:.3f}  {:6.0f} steps/s  ETA {}",
                                           k + 1, config.episodes, last_return, eps, rate, duration_text(eta));
      if (options.interactive) std::cout << '\r' << line << "\033[K" << (last ? "\n" : "") << std::flush;
      else std::cout << line << std::endl;
    }
  }

  TrainResult result;
  result.run_dir = run_dir;
  result.total_steps = total_steps;
  result.episodes = config.episodes;
  result.wall_seconds = seconds_since(t0);
  result.steps_per_second = static_cast<double>(total_steps - warmup_steps) / std::max(seconds_since(t_train), 1e-9);
  if (!final_returns.empty()) {
    double sum = 0, sq = 0;
    for (double r : final_returns) sum += r;
    result.final_test_mean = sum / final_returns.size();
    for (double r : final_returns) sq += (r - result.final_test_mean) * (r - result.final_test_mean);
    result.final_test_std = std::sqrt(sq / final_returns.size());
  }

  agent.save((dir / "agent.pt").string());
  PolicyMetadata meta;
  meta.env_id = config.env;
  meta.observation_size = n_obs;
  meta.action_size = n_act;
  meta.action_low = env->spec().action_space.low;
  meta.action_high = env->spec().action_space.high;
  meta.scale_actions = config.scale_actions;
  meta.clip_actions = config.clip_actions;
  meta.preset = config.preset;
  meta.config_toml = to_toml(config);
  meta.seed = config.seed;
  meta.training_steps = total_steps;
  meta.training_episodes = config.episodes;
  meta.final_test_return = result.final_test_mean;
  meta.torch_version = build_info().torch_version;
  export_actor(agent.actor, actions, meta, (dir / "actor.pt").string());

  nlohmann::json summary;
  summary["env"] = config.env;
  summary["noise"] = config.noise;
  summary["seed"] = config.seed;
  summary["episodes"] = config.episodes;
  summary["total_steps"] = total_steps;
  summary["final_test_returns"] = final_returns;
  summary["final_test_mean"] = result.final_test_mean;
  summary["final_test_std"] = result.final_test_std;
  summary["wall_seconds"] = result.wall_seconds;
  summary["train_steps_per_second"] = result.steps_per_second;
  summary["device"] = device.str();
  summary["threads"] = config.threads;
  write_text_file((dir / "summary.json").string(), summary.dump(2) + "\n");
  return result;
}

}  // namespace ddpg
