#include "ddpg/trainer.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <ATen/CPUGeneratorImpl.h>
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
#ifdef DDPG_HAVE_RENDER
#include "ddpg/render.h"
#endif
#include "ddpg/run_files.h"
#include "ddpg/statistics.h"

namespace ddpg {
namespace {

namespace fs = std::filesystem;

// Independent random streams, all derived from config.seed.
enum Stream : std::uint64_t { kTorchInit = 1, kTrainEnv, kWarmup, kNoise, kSampling, kTestEnv };

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

const char* const kEpisodeColumns[] = {"episode", "total_steps", "return", "length", "eps", "critic_loss",
                                       "actor_loss", "mean_q", "updates", "wall_s"};
const char* const kEvalColumns[] = {"after_episode", "total_steps", "test_episode", "return", "length", "terminated"};

// A resumed run may change only the keys resume_may_change() allows.
void refuse_changes(const Config& original, const Config& now, const std::string& what) {
  for (const auto& key : differing_keys(original, now)) {
    if (resume_may_change(key)) continue;
    throw UsageError(fmt::format("cannot resume {} with a different '{}' (the run has {}); only episodes, "
                                 "checkpoint_every, keep_checkpoints, device and threads may change",
                                 what, key, value_text(original, key)));
  }
}

// One training run: Algorithm 1 with the report's warm-up and eps schedule.
// All of its state lives here so that a checkpoint can capture it whole,
// between any two environment steps.
class Trainer {
 public:
  Trainer(const Config& config, const std::string& run_dir, const TrainOptions& options)
      : config_(config),
        dir_(run_dir),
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
        s_(n_obs_), s2_(n_obs_), mu_(n_act_), a_(n_act_), env_a_(n_act_), n_(n_act_) {}

  void start_new() {
    episodes_csv_ = CsvWriter(path("episodes.csv"), {std::begin(kEpisodeColumns), std::end(kEpisodeColumns)});
    eval_csv_ = CsvWriter(path("eval.csv"), {std::begin(kEvalColumns), std::end(kEvalColumns)});
  }

  TrainResult run();
  void save_checkpoint();
  void load_checkpoint(const std::string& file);
  bool complete() const { return episode_ >= config_.warmup_episodes + config_.episodes && !in_episode_; }

 private:
  std::string path(const std::string& name) const { return (fs::path(dir_) / name).string(); }
  void begin_episode();
  void end_episode();
  void evaluate(int after_episode);
  void finish(TrainResult& result);
  void check_finite(double value, const char* what) const {
    if (std::isfinite(value)) return;
    const std::string where = warming_up() ? fmt::format("warm-up episode {}", episode_)
                                           : fmt::format("training episode {}", training_episode());
    throw Error(fmt::format("training stopped: {} became {} in {} at env step {}; {}", what, value, where,
                            total_steps_ + 1,
                            last_checkpoint_.empty() ? "no checkpoint was written yet"
                                                     : "the last good checkpoint is " + last_checkpoint_));
  }
  bool warming_up() const { return episode_ < config_.warmup_episodes; }
  int training_episode() const { return episode_ - config_.warmup_episodes; }

  Config config_;
  std::string dir_;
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
  CsvWriter episodes_csv_, eval_csv_;

  // Where the run stands. Episodes [0, warmup) are the warm-up.
  int episode_ = 0;
  bool in_episode_ = false;
  bool env_seeded_ = false;  // the first reset seeds the training env; later ones continue its stream
  long long total_steps_ = 0;
  long long warmup_steps_ = 0;
  double episode_return_ = 0;
  int episode_length_ = 0;
  double eps_ = 0;
  double wall_before_ = 0;   // wall seconds of earlier sessions of this run
  long long train_steps_before_ = 0;  // total steps when this session started
  int session_first_episode_ = 0;      // training episode this session started at
  std::vector<double> final_returns_;
  std::string last_checkpoint_;
  std::vector<float> s_, s2_, mu_, a_;
  std::vector<double> env_a_, n_;
  Clock::time_point t0_ = Clock::now();
};

void Trainer::begin_episode() {
  // Initialize the random process N; receive the initial observation s_1.
  if (!warming_up()) {
    eps_ = eps_schedule_(training_episode());
    noise_->on_episode_start();
  }
  env_->reset(env_seeded_ ? std::nullopt : std::optional<std::uint64_t>(derive_seed(config_.seed, kTrainEnv)),
              s_.data());
  env_seeded_ = true;
  episode_return_ = 0;
  episode_length_ = 0;
  in_episode_ = true;
}

TrainResult Trainer::run() {
  const int all_episodes = config_.warmup_episodes + config_.episodes;
  const auto t_session = Clock::now();
  const long long steps_at_start = total_steps_;
  session_first_episode_ = std::max(0, training_episode());
  while (episode_ < all_episodes) {
    if (!in_episode_) begin_episode();
    if (warming_up()) {
      // Warm-up (report sec. 3.3): uniform random actions over the env's bounds, stored, no updates.
      for (std::int64_t i = 0; i < n_act_; ++i)
        env_a_[i] = warmup_rng_.uniform(env_->spec().action_space.low[i], env_->spec().action_space.high[i]);
      actions_.from_env(env_a_.data(), a_.data());
    } else {
      // Select a_t = mu(s_t) + eps_k N_t
      agent_.act(s_.data(), mu_.data());
      for (float m : mu_) check_finite(m, "the actor's action");
      noise_->sample(noise_rng_, n_.data());
      actions_.explore(mu_.data(), n_.data(), eps_, a_.data());
      actions_.to_env(a_.data(), env_a_.data());
    }
    // Execute a_t, observe r_t and s_{t+1}
    const StepResult r = env_->step(env_a_.data(), s2_.data());
    for (float x : s2_) check_finite(x, "an observation");
    // Store (s_t, a_t, r_t, s_{t+1}) in R
    replay_.add(s_.data(), a_.data(), r.reward, s2_.data(), r.terminated);
    ++total_steps_;
    // Sample a minibatch; update critic, actor and targets
    if (!warming_up() && replay_.size() >= config_.batch_size)
      agent_.update(replay_.sample(config_.batch_size, sampling_rng_));
    episode_return_ += r.reward;
    ++episode_length_;
    s_.swap(s2_);
    if (r.terminated || r.truncated) end_episode();

    if (options_.stop_signal && options_.stop_signal->load() != 0) {
      save_checkpoint();
      TrainResult stopped;
      stopped.run_dir = dir_;
      stopped.total_steps = total_steps_;
      stopped.episodes = std::max(0, training_episode());
      stopped.stopped_by_signal = options_.stop_signal->load();
      return stopped;
    }
  }
  TrainResult result;
  result.steps_per_second = static_cast<double>(total_steps_ - std::max(steps_at_start, warmup_steps_)) /
                            std::max(seconds_since(t_session), 1e-9);
  finish(result);
  return result;
}

void Trainer::end_episode() {
  in_episode_ = false;
  const int k = training_episode();
  ++episode_;
  if (k < 0) {  // a warm-up episode ends
    warmup_steps_ = total_steps_;
    return;
  }
  const UpdateStats stats = agent_.take_update_stats();
  check_finite(episode_return_, "the episode return");
  if (stats.updates > 0) {
    check_finite(stats.critic_loss, "the critic loss");
    check_finite(stats.actor_loss, "the actor loss");
  }
  const double nan = std::nan("");
  const double wall = wall_before_ + seconds_since(t0_);
  episodes_csv_.row({std::to_string(k), std::to_string(total_steps_), format_number(episode_return_),
                     std::to_string(episode_length_), format_number(eps_),
                     format_number(stats.updates ? stats.critic_loss : nan),
                     format_number(stats.updates ? stats.actor_loss : nan),
                     format_number(stats.updates ? stats.mean_q : nan), std::to_string(stats.updates),
                     fmt::format("{:.3f}", wall)});

  const bool last = k + 1 == config_.episodes;
  if (config_.test_episodes > 0 && (last || (config_.test_every > 0 && (k + 1) % config_.test_every == 0)))
    evaluate(k);
  if (last || (config_.checkpoint_every > 0 && (k + 1) % config_.checkpoint_every == 0)) save_checkpoint();

  if (options_.interactive || (options_.log_every > 0 && ((k + 1) % options_.log_every == 0 || last))) {
    const double elapsed = seconds_since(t0_);
    const long long steps = total_steps_ - std::max(train_steps_before_, warmup_steps_);
    const double rate = static_cast<double>(steps) / std::max(elapsed, 1e-9);
    const int done_now = k + 1 - session_first_episode_;
    const double eta = elapsed / std::max(done_now, 1) * (config_.episodes - k - 1);
    const std::string line = fmt::format("episode {}/{}  return {:9.2f}  eps {:.3f}  {:6.0f} steps/s  ETA {}", k + 1,
                                         config_.episodes, episode_return_, eps_, rate, duration_text(eta));
    if (options_.interactive) std::cout << '\r' << line << "\033[K" << (last ? "\n" : "") << std::flush;
    else std::cout << line << std::endl;
  }
}

void Trainer::evaluate(int after_episode) {
  final_returns_.clear();
  for (int i = 0; i < config_.test_episodes; ++i) {
    StepObserver draw;
#ifdef DDPG_HAVE_RENDER
    std::unique_ptr<AnimationWriter> gif;
    const bool last = after_episode + 1 == config_.episodes;
    if (i == 0 && options_.render_every > 0 && ((after_episode + 1) % options_.render_every == 0 || last)) {
      fs::create_directories(path("renders"));
      gif = make_animation_writer(path(fmt::format("renders/episode-{:05d}.gif", after_episode + 1)), 30);
      draw = [&](const Env& env, const std::vector<double>& a, int t, double total) {
        gif->add(draw_env(env, a, fmt::format("{}  after episode {}  t {}  R {:.1f}", config_.env, after_episode + 1, t, total),
                          250, 250));
      };
    }
#endif
    const EpisodeResult e = run_test_episode(agent_, actions_, *test_env_, test_episode_seed(config_.seed, i), draw);
#ifdef DDPG_HAVE_RENDER
    if (gif) gif->finish();
#endif
    eval_csv_.row({std::to_string(after_episode), std::to_string(total_steps_), std::to_string(i),
                   format_number(e.total_reward), std::to_string(e.length), e.reached_terminal ? "1" : "0"});
    final_returns_.push_back(e.total_reward);
  }
}

void Trainer::finish(TrainResult& result) {
  result.run_dir = dir_;
  result.total_steps = total_steps_;
  result.episodes = config_.episodes;
  result.wall_seconds = wall_before_ + seconds_since(t0_);
  if (!final_returns_.empty()) {
    const Summary s = summarize(final_returns_);
    result.final_test_mean = s.mean;
    result.final_test_std = s.std;
  }

  write_file_atomically(path("agent.pt"), [&](const std::string& tmp) { agent_.save(tmp); });
  const PolicyMetadata meta =
      policy_metadata(config_, env_->spec(), total_steps_, config_.episodes, result.final_test_mean);
  write_file_atomically(path("actor.pt"),
                        [&](const std::string& tmp) { export_actor(agent_.actor, actions_, meta, tmp); });

  nlohmann::json summary;
  summary["env"] = config_.env;
  summary["noise"] = config_.noise;
  summary["seed"] = config_.seed;
  summary["episodes"] = config_.episodes;
  summary["total_steps"] = total_steps_;
  summary["final_test_returns"] = final_returns_;
  summary["final_test_mean"] = result.final_test_mean;
  summary["final_test_std"] = result.final_test_std;
  summary["wall_seconds"] = result.wall_seconds;
  summary["train_steps_per_second"] = result.steps_per_second;
  summary["device"] = device_.str();
  summary["threads"] = config_.threads;
  write_file_atomically(path("summary.json"),
                        [&](const std::string& tmp) { write_text_file(tmp, summary.dump(2) + "\n"); });
}

// ---- checkpoints ------------------------------------------------------------------

void Trainer::save_checkpoint() {
  nlohmann::json state;
  state["format_version"] = kCheckpointFormatVersion;
  state["config_toml"] = to_toml(config_);
  state["episode"] = episode_;
  state["in_episode"] = in_episode_;
  state["env_seeded"] = env_seeded_;
  state["total_steps"] = total_steps_;
  state["warmup_steps"] = warmup_steps_;
  state["episode_return"] = episode_return_;
  state["episode_length"] = episode_length_;
  state["eps"] = eps_;
  state["wall_seconds"] = wall_before_ + seconds_since(t0_);
  state["final_returns"] = final_returns_;
  state["observation"] = s_;
  state["env_state"] = env_->state();
  state["env_elapsed_steps"] = env_->elapsed_steps();
  state["rng_train_env"] = env_->rng().state();
  state["rng_warmup"] = warmup_rng_.state();
  state["rng_noise"] = noise_rng_.state();
  state["rng_sampling"] = sampling_rng_.state();
  state["noise_state"] = noise_->state();
  state["replay_size"] = replay_.size();
  state["replay_position"] = replay_.position();
  state["episodes_csv_offset"] = episodes_csv_.offset();
  state["eval_csv_offset"] = eval_csv_.offset();

  auto write = [&](const std::string& tmp) {
    torch::serialize::OutputArchive archive;
    archive.write("state_json", c10::IValue(state.dump()));
    torch::serialize::OutputArchive agent;
    agent_.save_state(agent);
    archive.write("agent", agent);
    torch::serialize::OutputArchive replay;
    replay.write("states", replay_.states, true);
    replay.write("actions", replay_.actions, true);
    replay.write("rewards", replay_.rewards, true);
    replay.write("next_states", replay_.next_states, true);
    replay.write("terminals", replay_.terminals, true);
    archive.write("replay", replay);
    archive.write("torch_rng", at::detail::getDefaultCPUGenerator().get_state(), true);
    try {
      archive.save_to(tmp);
    } catch (const c10::Error& e) {
      throw Error("cannot write checkpoint '" + tmp + "': " + e.what_without_backtrace());
    }
  };
  last_checkpoint_ = commit_checkpoint(path("checkpoints"), total_steps_, write, config_.keep_checkpoints);
}

void Trainer::load_checkpoint(const std::string& file) {
  nlohmann::json state;
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(file, device_);
    c10::IValue json;
    archive.read("state_json", json);
    state = nlohmann::json::parse(json.toStringRef());
    torch::serialize::InputArchive agent, replay;
    archive.read("agent", agent);
    agent_.load_state(agent);
    archive.read("replay", replay);
    torch::NoGradGuard no_grad;
    for (auto [name, tensor] : {std::pair{"states", &replay_.states}, std::pair{"actions", &replay_.actions},
                                std::pair{"rewards", &replay_.rewards}, std::pair{"next_states", &replay_.next_states},
                                std::pair{"terminals", &replay_.terminals}}) {
      torch::Tensor t;
      replay.read(name, t, true);
      if (t.sizes() != tensor->sizes()) throw Error(std::string("replay tensor '") + name + "' has the wrong shape");
      tensor->copy_(t);
    }
    torch::Tensor rng;
    archive.read("torch_rng", rng, true);
    at::Generator generator = at::detail::getDefaultCPUGenerator();
    generator.set_state(rng.to(torch::kCPU));
  } catch (const c10::Error& e) {
    throw Error("cannot read checkpoint '" + file + "': " + e.what_without_backtrace());
  }
  try {
    // The checkpoint's own config, not only config.toml (which a person may have edited).
    Config saved;
    apply_toml(saved, state.at("config_toml").get<std::string>(), file);
    refuse_changes(saved, config_, "from '" + file + "'");
    replay_.restore(state.at("replay_size").get<std::int64_t>(), state.at("replay_position").get<std::int64_t>());
    episode_ = state.at("episode").get<int>();
    in_episode_ = state.at("in_episode").get<bool>();
    env_seeded_ = state.at("env_seeded").get<bool>();
    total_steps_ = state.at("total_steps").get<long long>();
    warmup_steps_ = state.at("warmup_steps").get<long long>();
    episode_return_ = state.at("episode_return").get<double>();
    episode_length_ = state.at("episode_length").get<int>();
    eps_ = state.at("eps").get<double>();
    wall_before_ = state.at("wall_seconds").get<double>();
    final_returns_ = state.at("final_returns").get<std::vector<double>>();
    s_ = state.at("observation").get<std::vector<float>>();
    if (in_episode_)
      env_->set_state(state.at("env_state").get<std::vector<double>>(), state.at("env_elapsed_steps").get<int>());
    env_->rng().set_state(state.at("rng_train_env").get<std::string>());
    warmup_rng_.set_state(state.at("rng_warmup").get<std::string>());
    noise_rng_.set_state(state.at("rng_noise").get<std::string>());
    sampling_rng_.set_state(state.at("rng_sampling").get<std::string>());
    noise_->set_state(state.at("noise_state").get<std::vector<double>>());
    train_steps_before_ = total_steps_;
    last_checkpoint_ = file;
    episodes_csv_ = CsvWriter::reopen(path("episodes.csv"), state.at("episodes_csv_offset").get<long>());
    eval_csv_ = CsvWriter::reopen(path("eval.csv"), state.at("eval_csv_offset").get<long>());
  } catch (const nlohmann::json::exception& e) {
    throw Error("checkpoint '" + file + "' is incomplete: " + e.what());
  }
}

}  // namespace

std::uint64_t test_episode_seed(std::uint64_t run_seed, int i) {
  return derive_seed(derive_seed(run_seed, kTestEnv), static_cast<std::uint64_t>(i));
}

EpisodeResult run_test_episode(DDPG& agent, const ActionMap& actions, Env& env, std::uint64_t seed,
                               const StepObserver& on_step) {
  const std::size_t n_obs = env.observation_size(), n_act = env.action_size();
  std::vector<float> s(n_obs), mu(n_act), a(n_act);
  std::vector<double> env_a(n_act);
  EpisodeResult result;
  env.reset(seed, s.data());
  if (on_step) on_step(env, {}, 0, 0.0);
  for (;;) {
    agent.act(s.data(), mu.data());
    actions.exploit(mu.data(), a.data());
    actions.to_env(a.data(), env_a.data());
    const StepResult r = env.step(env_a.data(), s.data());
    result.total_reward += r.reward;
    ++result.length;
    if (on_step) on_step(env, env_a, result.length, result.total_reward);
    if (r.terminated) result.reached_terminal = true;
    if (r.terminated || r.truncated) return result;
  }
}

TrainResult train(const Config& config, const std::string& run_dir, const TrainOptions& options) {
  validate(config, "config");
  configure_runtime(config.threads);
  resolve_device(config.device);  // fail before touching the directory
  create_run_directory(run_dir);
  const DirectoryLock lock(run_dir, "run directory");
  write_text_file((fs::path(run_dir) / "config.toml").string(), to_toml(config));
  torch::manual_seed(derive_seed(config.seed, kTorchInit));  // the networks' initial weights
  Trainer trainer(config, run_dir, options);
  trainer.start_new();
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
  Trainer trainer(config, run_dir, options);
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
  write_text_file((fs::path(run_dir) / "config.toml").string(), to_toml(config));
  return trainer.run();
}

}  // namespace ddpg
