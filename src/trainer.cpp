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
#include "ddpg/checkpoint.h"
#include "ddpg/ddpg.h"
#include "ddpg/envs/registry.h"
#include "ddpg/errors.h"
#include "ddpg/exploration.h"
#include "ddpg/policy.h"
#include "ddpg/replay_buffer.h"
#include "ddpg/seeding.h"
#include "ddpg/statistics.h"

namespace ddpg {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// Where a run stands between two env steps: the trainer's own part of a checkpoint.
struct Progress {
  int episode = 0;  // episodes begun; [0, warmup_episodes) are the warm-up
  bool in_episode = false;
  bool env_seeded = false;  // the first reset seeds the training env; later ones continue its stream
  std::int64_t total_steps = 0, warmup_steps = 0;
  double episode_return = 0;
  int episode_length = 0;
  double eps = 0;
  double wall_seconds = 0;  // over all sessions, at the checkpoint
  std::vector<double> final_returns;
  std::vector<float> observation;
  std::string config_toml;  // the run's config: a resume may change only some keys
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE(Progress, episode, in_episode, env_seeded, total_steps, warmup_steps,
                                   episode_return, episode_length, eps, wall_seconds, final_returns, observation,
                                   config_toml)

// A resumed run may change only the keys resume_may_change() allows.
void refuse_changes(const Config& original, const Config& now, const std::string& what) {
  for (const auto& key : differing_keys(original, now)) {
    if (resume_may_change(key)) continue;
    throw UsageError(fmt::format("cannot resume {} with a different '{}' (the run has {}); only episodes, "
                                 "checkpoint_every, keep_checkpoints, device, threads and engine may change",
                                 what, key, value_text(original, key)));
  }
}

// One training run: Algorithm 1 with the report's warm-up and eps schedule.
class Trainer {
 public:
  Trainer(const Config& config, RunDirectory files, const TrainOptions& options)
      : config_(config),
        files_(std::move(files)),
        options_(options),
        device_(resolve_device(config.device)),
        env_(make_env(config.env)),
        test_env_(make_env(config.env)),  // a separate instance, as the reference's testenv
        n_obs_(static_cast<std::int64_t>(env_->observation_size())),
        n_act_(static_cast<std::int64_t>(env_->action_size())),
        actions_(env_->spec().action_space, config.scale_actions, config.clip_actions),
        agent_(config, n_obs_, n_act_, device_),
        replay_(config.buffer_size, n_obs_, n_act_, device_),
        noise_(make_noise(config, static_cast<std::size_t>(n_act_))),
        eps_schedule_{config.eps_start, config.eps_decay, config.eps_min},
        warmup_rng_(derive_seed(config.seed, kWarmup)),
        noise_rng_(derive_seed(config.seed, kNoise)),
        sampling_rng_(derive_seed(config.seed, kSampling)),
        s2_(n_obs_), mu_(n_act_), a_(n_act_), env_a_(n_act_), n_(n_act_) {
    p_.observation.assign(static_cast<std::size_t>(n_obs_), 0.0f);
  }

  TrainResult run();
  void save_checkpoint();
  void load_checkpoint(const std::string& file);
  bool complete() const { return p_.episode >= config_.warmup_episodes + config_.episodes && !p_.in_episode; }
  void write_config() { files_.write_config(config_); }

 private:
  std::vector<CheckpointPart> checkpoint_parts();
  void begin_episode();
  void end_episode();
  void evaluate(int after_episode);
  TrainResult finish(double steps_per_second);
  double wall_seconds() const { return wall_before_ + seconds_since(t0_); }
  bool warming_up() const { return p_.episode < config_.warmup_episodes; }
  int training_episode() const { return p_.episode - config_.warmup_episodes; }
  void check_finite(double value, const char* what) const;

  Config config_;
  RunDirectory files_;
  TrainOptions options_;
  torch::Device device_;
  std::unique_ptr<Env> env_, test_env_;
  std::int64_t n_obs_, n_act_;
  ActionMap actions_;
  DDPG agent_;
  ReplayBuffer replay_;
  std::unique_ptr<ExplorationNoise> noise_;
  EpsilonSchedule eps_schedule_;
  Rng warmup_rng_, noise_rng_, sampling_rng_;
  Progress p_;
  double wall_before_ = 0;  // wall seconds of earlier sessions of this run
  std::string last_checkpoint_, loading_from_;
  std::vector<float> s2_, mu_, a_;
  std::vector<double> env_a_, n_;
  Clock::time_point t0_ = Clock::now();
};

void Trainer::begin_episode() {
  // Initialize the random process N; receive the initial observation s_1.
  if (!warming_up()) {
    p_.eps = eps_schedule_(training_episode());
    noise_->on_episode_start();
  }
  env_->reset(p_.env_seeded ? std::nullopt : std::optional<std::uint64_t>(derive_seed(config_.seed, kTrainEnv)),
              p_.observation.data());
  p_.env_seeded = true;
  p_.episode_return = 0;
  p_.episode_length = 0;
  p_.in_episode = true;
}

TrainResult Trainer::run() {
  const int all_episodes = config_.warmup_episodes + config_.episodes;
  const auto t_session = Clock::now();
  const std::int64_t steps_at_start = p_.total_steps;
  std::vector<float>& s = p_.observation;
  while (p_.episode < all_episodes) {
    if (!p_.in_episode) begin_episode();
    if (warming_up()) {
      // Warm-up (report sec. 3.3): uniform random actions over the env's bounds, stored, no updates.
      for (std::int64_t i = 0; i < n_act_; ++i)
        env_a_[i] = warmup_rng_.uniform(env_->spec().action_space.low[i], env_->spec().action_space.high[i]);
      actions_.from_env(env_a_.data(), a_.data());
    } else {
      // Select a_t = mu(s_t) + eps_k N_t
      agent_.act(s.data(), mu_.data());
      for (float m : mu_) check_finite(m, "the actor's action");
      noise_->sample(noise_rng_, n_.data());
      actions_.explore(mu_.data(), n_.data(), p_.eps, a_.data());
      actions_.to_env(a_.data(), env_a_.data());
    }
    // Execute a_t, observe r_t and s_{t+1}
    const StepResult r = env_->step(env_a_.data(), s2_.data());
    for (float x : s2_) check_finite(x, "an observation");
    // Store (s_t, a_t, r_t, s_{t+1}) in R
    replay_.add(s.data(), a_.data(), r.reward, s2_.data(), r.terminated);
    ++p_.total_steps;
    // Sample a minibatch; update critic, actor and targets
    if (!warming_up() && replay_.size() >= config_.batch_size)
      agent_.update(replay_.sample(config_.batch_size, sampling_rng_));
    p_.episode_return += r.reward;
    ++p_.episode_length;
    s.swap(s2_);
    if (r.terminated || r.truncated) end_episode();

    if (options_.stop_signal && options_.stop_signal->load() != 0) {
      save_checkpoint();
      TrainResult stopped;
      stopped.run_dir = files_.dir();
      stopped.total_steps = p_.total_steps;
      stopped.episodes = std::max(0, training_episode());
      stopped.stopped_by_signal = options_.stop_signal->load();
      return stopped;
    }
  }
  return finish(static_cast<double>(p_.total_steps - std::max(steps_at_start, p_.warmup_steps)) /
                std::max(seconds_since(t_session), 1e-9));
}

void Trainer::end_episode() {
  p_.in_episode = false;
  const int k = training_episode();
  ++p_.episode;
  if (k < 0) {  // a warm-up episode ends
    p_.warmup_steps = p_.total_steps;
    return;
  }
  EpisodeRecord record{k, p_.total_steps, p_.episode_return, p_.episode_length, p_.eps, agent_.take_update_stats(),
                       wall_seconds()};
  check_finite(record.episode_return, "the episode return");
  if (record.stats.updates > 0) {
    check_finite(record.stats.critic_loss, "the critic loss");
    check_finite(record.stats.actor_loss, "the actor loss");
  }
  files_.record_episode(record);
  const bool last = k + 1 == config_.episodes;
  if (config_.test_episodes > 0 && (last || (config_.test_every > 0 && (k + 1) % config_.test_every == 0)))
    evaluate(k);
  if (last || (config_.checkpoint_every > 0 && (k + 1) % config_.checkpoint_every == 0)) save_checkpoint();
  if (options_.observer.on_episode) options_.observer.on_episode(record);
}

void Trainer::evaluate(int after_episode) {
  // mu(s) without noise, on the separate test env, from the same starts every time.
  const ActionFn policy = [this](const float* s, double* env_action) {
    agent_.act(s, mu_.data());
    actions_.exploit(mu_.data(), a_.data());
    actions_.to_env(a_.data(), env_action);
  };
  p_.final_returns.clear();
  for (int i = 0; i < config_.test_episodes; ++i) {
    RolloutOptions watch;
    if (options_.observer.watch_test_episode) watch.on_step = options_.observer.watch_test_episode(after_episode, i);
    const EpisodeResult e = rollout(*test_env_, test_episode_seed(config_.seed, i), policy, watch);
    files_.record_test_episode(after_episode, p_.total_steps, i, e);
    p_.final_returns.push_back(e.total_reward);
  }
}

void Trainer::check_finite(double value, const char* what) const {
  if (std::isfinite(value)) return;
  const std::string where = warming_up() ? fmt::format("warm-up episode {}", p_.episode)
                                         : fmt::format("training episode {}", training_episode());
  throw Error(fmt::format("training stopped: {} became {} in {} at env step {}; {}", what, value, where,
                          p_.total_steps + 1,
                          last_checkpoint_.empty() ? "no checkpoint was written yet"
                                                   : "the last good checkpoint is " + last_checkpoint_));
}

TrainResult Trainer::finish(double steps_per_second) {
  TrainResult result;
  result.run_dir = files_.dir();
  result.total_steps = p_.total_steps;
  result.episodes = config_.episodes;
  result.wall_seconds = wall_seconds();
  result.steps_per_second = steps_per_second;
  if (!p_.final_returns.empty()) {
    const Summary s = summarize(p_.final_returns);
    result.final_test_mean = s.mean;
    result.final_test_std = s.std;
  }
  const RunSummary summary{config_.env, config_.noise, config_.seed, config_.episodes, p_.total_steps,
                           p_.final_returns, result.final_test_mean, result.final_test_std, result.wall_seconds,
                           result.steps_per_second, device_.str(), config_.threads};
  files_.finish(agent_, actions_,
                policy_metadata(config_, env_->spec(), p_.total_steps, config_.episodes, result.final_test_mean),
                summary);
  return result;
}

// ---- checkpoints ------------------------------------------------------------------

std::vector<CheckpointPart> Trainer::checkpoint_parts() {
  return {
      {"progress",
       [this](torch::serialize::OutputArchive& a) {
         Progress p = p_;
         p.wall_seconds = wall_seconds();
         p.config_toml = to_toml(config_);
         a.write("json", c10::IValue(nlohmann::json(p).dump()));
       },
       [this](torch::serialize::InputArchive& a) {
         c10::IValue json;
         a.read("json", json);
         Progress p = nlohmann::json::parse(json.toStringRef()).get<Progress>();
         // The checkpoint's own config, not only config.toml (which a person may have edited).
         Config saved;
         apply_toml(saved, p.config_toml, "the checkpoint");
         refuse_changes(saved, config_, "from '" + loading_from_ + "'");
         if (static_cast<std::int64_t>(p.observation.size()) != n_obs_)
           throw Error("the checkpoint's observation has the wrong size");
         p_ = std::move(p);
         wall_before_ = p_.wall_seconds;
         t0_ = Clock::now();
       }},
      {"agent", [this](torch::serialize::OutputArchive& a) { agent_.save_state(a); },
       [this](torch::serialize::InputArchive& a) { agent_.load_state(a); }},
      {"replay", [this](torch::serialize::OutputArchive& a) { replay_.save(a); },
       [this](torch::serialize::InputArchive& a) { replay_.load(a); }},
      {"noise", [this](torch::serialize::OutputArchive& a) { noise_->save(a); },
       [this](torch::serialize::InputArchive& a) { noise_->load(a); }},
      env_part("train_env", *env_),
      rng_part("warmup_rng", warmup_rng_),
      rng_part("noise_rng", noise_rng_),
      rng_part("sampling_rng", sampling_rng_),
      torch_rng_part(),
      files_.checkpoint_part(),
  };
}

void Trainer::save_checkpoint() {
  last_checkpoint_ =
      write_checkpoint((fs::path(files_.dir()) / "checkpoints").string(), p_.total_steps, checkpoint_parts(),
                       config_.keep_checkpoints);
}

void Trainer::load_checkpoint(const std::string& file) {
  loading_from_ = file;
  read_checkpoint(file, checkpoint_parts(), device_);
  last_checkpoint_ = file;
}

}  // namespace

TrainResult train(const Config& config, const std::string& run_dir, const TrainOptions& options) {
  validate(config, "config");
  configure_runtime(config.threads);
  resolve_device(config.device);  // fail before touching the directory
  create_run_directory(run_dir);
  const DirectoryLock lock(run_dir, "run directory");
  torch::manual_seed(derive_seed(config.seed, kTorchInit));  // the networks' initial weights
  Trainer trainer(config, RunDirectory::create(run_dir, config), options);
  return trainer.run();
}

Config load_run_config(const std::string& run_dir) {
  const fs::path dir(run_dir);
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw UsageError("--resume: '" + run_dir + "' is not a directory");
  if (!fs::exists(dir / "config.toml", ec) || !fs::is_directory(dir / "checkpoints", ec))
    throw UsageError("--resume: '" + run_dir + "' is not a run directory (no config.toml and checkpoints/)");
  return load_config_file((dir / "config.toml").string());
}

TrainResult resume(const std::string& run_dir, const Config& config, const TrainOptions& options) {
  validate(config, "config");
  const Config original = load_run_config(run_dir);
  const DirectoryLock lock(run_dir, "run directory");
  refuse_changes(original, config, "'" + run_dir + "'");
  configure_runtime(config.threads);
  const CheckpointSearch found = find_latest_checkpoint((fs::path(run_dir) / "checkpoints").string());
  for (const auto& p : found.problems) std::cerr << "ddpg: warning: skipping " << p << "\n";
  if (!found.latest) throw Error("cannot resume '" + run_dir + "': no valid checkpoint in its checkpoints/");
  torch::manual_seed(derive_seed(config.seed, kTorchInit));  // overwritten by the checkpoint's weights
  Trainer trainer(config, RunDirectory::reopen(run_dir), options);
  trainer.load_checkpoint(*found.latest);
  std::cout << "from " << *found.latest << "\n";
  // Complete but without summary.json: stopped after the last checkpoint;
  // run() then only writes the final files.
  std::error_code ec;
  if (trainer.complete() && fs::exists(fs::path(run_dir) / "summary.json", ec)) {
    TrainResult done;
    done.run_dir = run_dir;
    done.already_complete = true;
    return done;
  }
  trainer.write_config();
  return trainer.run();
}

}  // namespace ddpg
