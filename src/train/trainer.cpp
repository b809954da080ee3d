#include "ddpg/train/trainer.h"

#include <sys/resource.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <filesystem>
#include <optional>
#include <thread>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "ddpg/train/action_map.h"
#include "ddpg/agent/batched_ddpg.h"
#include "ddpg/agent/update.h"
#include "ddpg/train/build_info.h"
#include "ddpg/train/checkpoint.h"
#include "ddpg/envs/registry.h"
#include "ddpg/base/errors.h"
#include "ddpg/train/exploration.h"
#include "ddpg/policy/policy.h"
#include "ddpg/train/replay_buffer.h"
#include "ddpg/base/seeding.h"
#include "ddpg/base/statistics.h"

namespace ddpg {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// Where a run stands between two env steps: its own part of a checkpoint.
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
  // keep_best: the best test mean so far and the training episode after which it came (-1: none yet).
  double best_test_mean = 0;
  int best_after_episode = -1;
  std::int64_t best_total_steps = 0;
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(Progress, episode, in_episode, env_seeded, total_steps, warmup_steps,
                                                episode_return, episode_length, eps, wall_seconds, final_returns,
                                                observation, config_toml, best_test_mean, best_after_episode,
                                                best_total_steps)

// A resumed run may change only the keys resume_may_change() allows.
void refuse_changes(const Config& original, const Config& now, const std::string& what) {
  for (const auto& key : differing_keys(original, now)) {
    if (resume_may_change(key)) continue;
    throw UsageError(fmt::format("cannot resume {} with a different '{}' (the run has {}); only episodes, "
                                 "checkpoint_every, keep_checkpoints, device, threads, engine and cuda_graphs may "
                                 "change",
                                 what, key, value_text(original, key)));
  }
}

// ---- the agents of a group ------------------------------------------------------------

// The agents of a group's runs (one for a single run) with their replay memories: one Update
// (update.h) trains them all, on the path choose_update() picks.
class Agents {
 public:
  Agents(const std::vector<Config>& configs, std::int64_t obs, std::int64_t act, torch::Device device, bool group,
         const TrainObserver& observer)
      : update_(make_update(configs, obs, act, device, group, graph_options(observer))),
        obs_(obs),
        act_(act),
        batch_size_(configs.front().batch_size) {
    for (const auto& c : configs)
      replays_.push_back(std::make_unique<ReplayBuffer>(c.buffer_size, obs, act, c.replay_with_replacement));
    Config cpu = configs.front();
    cpu.device = "cpu";
    loading_ = blank_state(cpu, obs, act, torch::kCPU);
    obs_rows_.assign(static_cast<std::size_t>(update_->size() * obs), 0.0f);
    mu_rows_.assign(static_cast<std::size_t>(update_->size() * act), 0.0f);
    updating_.assign(static_cast<std::size_t>(update_->size()), false);
    actor_updating_.assign(static_cast<std::size_t>(update_->size()), false);
  }
  // mu(s_k) into mu[k] for the runs k in `who`.
  void act(const std::vector<int>& who, const std::vector<const float*>& s, const std::vector<float*>& mu) {
    for (std::size_t i = 0; i < who.size(); ++i) std::copy_n(s[i], obs_, obs_rows_.data() + who[i] * obs_);
    update_->act(obs_rows_.data(), mu_rows_.data());
    for (std::size_t i = 0; i < who.size(); ++i) std::copy_n(mu_rows_.data() + who[i] * act_, act_, mu[i]);
  }
  ReplayBuffer& replay(int k) { return *replays_[static_cast<std::size_t>(k)]; }
  // One update of each agent k in `who`, on a minibatch its sampling generator draws from its replay
  // memory; its actor and targets too where `actor` says so (policy_frequency).
  void update(const std::vector<int>& who, const std::vector<Rng*>& sampling, const std::vector<bool>& actor) {
    std::fill(updating_.begin(), updating_.end(), false);
    std::fill(actor_updating_.begin(), actor_updating_.end(), false);
    for (std::size_t i = 0; i < who.size(); ++i) {
      replay(who[i]).sample_rows(batch_size_, *sampling[i], update_->minibatch(who[i]));
      updating_[static_cast<std::size_t>(who[i])] = true;
      actor_updating_[static_cast<std::size_t>(who[i])] = actor[i];
    }
    update_->update(updating_, actor_updating_);
  }
  UpdateStats take_update_stats(int k) { return update_->take_update_stats(k); }
  // Run k's agent as it is now: its test policy and its final files.
  const AgentState& agent(int k) { return update_->agent(k); }
  // Run k's agent (networks, Adam's state, sums) as a checkpoint part.
  CheckpointPart agent_part(int k) {
    return {"agent", [this, k](torch::serialize::OutputArchive& a) { update_->agent(k).save_state(a); },
            [this, k](torch::serialize::InputArchive& a) {
              loading_->load_state(a);
              update_->load_agent(k, *loading_);
            }};
  }

 private:
  // A capture given up is the observer's warning (the group's, not one run's).
  static GraphOptions graph_options(const TrainObserver& observer) {
    GraphOptions g;
    if (observer.on_warning) g.warn = [w = observer.on_warning](const std::string& m) { w(0, m); };
    return g;
  }

  std::unique_ptr<Update> update_;
  std::int64_t obs_, act_;
  int batch_size_;
  std::vector<std::unique_ptr<ReplayBuffer>> replays_;
  std::unique_ptr<AgentState> loading_;  // a checkpoint's agent, on its way in
  std::vector<float> obs_rows_, mu_rows_;
  std::vector<bool> updating_, actor_updating_;
};

// ---- one run ----------------------------------------------------------------------------

// Everything of one run but its agent: env, noise, generators, files, where it stands.
class Run {
 public:
  Run(int index, const Config& config, RunDirectory files)
      : index_(index),
        config_(config),
        files_(std::move(files)),
        env_(make_env(config.env)),
        test_env_(make_env(config.env)),  // a separate instance, as the reference's testenv
        actions_(env_->spec().action_space, config.scale_actions, config.clip_actions),
        noise_(make_noise(config, env_->action_size())),
        eps_schedule_{config.eps_start, config.eps_decay, config.eps_min},
        warmup_rng_(derive_seed(config.seed, kWarmup)),
        noise_rng_(derive_seed(config.seed, kNoise)),
        sampling_rng_(derive_seed(config.seed, kSampling)),
        s2_(env_->observation_size()),
        mu_(env_->action_size()),
        a_(env_->action_size()),
        env_a_(env_->action_size()),
        n_(env_->action_size()) {
    p_.observation.assign(env_->observation_size(), 0.0f);
  }

  const Config& config() const { return config_; }
  const Env& env() const { return *env_; }
  // The budget: total_timesteps env steps (ending mid-episode, as CleanRL's loop), else episodes.
  bool budget_spent() const {
    return config_.total_timesteps > 0 ? p_.total_steps >= config_.total_timesteps
                                       : p_.episode >= config_.warmup_episodes + config_.episodes;
  }
  bool complete() const { return budget_spent() && (config_.total_timesteps > 0 || !p_.in_episode); }
  // Random actions: whole warm-up episodes (the report's), or the first warmup_steps steps (CleanRL's learning_starts).
  bool warming_up() const { return p_.episode < config_.warmup_episodes || p_.total_steps < config_.warmup_steps; }
  int training_episode() const { return p_.episode - config_.warmup_episodes; }
  const float* observation() const { return p_.observation.data(); }
  float* mu() { return mu_.data(); }
  Rng& sampling_rng() { return sampling_rng_; }
  std::int64_t total_steps() const { return p_.total_steps; }
  void write_config() { files_.write_config(config_); }
  void start_session() {
    session_start_ = Clock::now();
    steps_at_start_ = p_.total_steps;
  }

  void begin_episode_if_needed() {
    if (p_.in_episode) return;
    // Initialize the random process N; receive the initial observation s_1.
    if (training_episode() >= 0) {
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

  // a_t (warm-up: uniform random; else mu(s_t) + eps_k N_t, mu already in mu()), executed and stored.
  StepResult step(ReplayBuffer& replay) {
    if (warming_up()) {
      // Warm-up (report sec. 3.3): uniform random actions over the env's bounds, stored, no updates.
      for (std::size_t i = 0; i < env_a_.size(); ++i)
        env_a_[i] = warmup_rng_.uniform(env_->spec().action_space.low[i], env_->spec().action_space.high[i]);
      actions_.from_env(env_a_.data(), a_.data());
    } else {
      for (float m : mu_) check_finite(m, "the actor's action");
      noise_->sample(noise_rng_, n_.data());
      actions_.explore(mu_.data(), n_.data(), p_.eps, a_.data());
      actions_.to_env(a_.data(), env_a_.data());
    }
    // Execute a_t, observe r_t and s_{t+1}
    const StepResult r = env_->step(env_a_.data(), s2_.data());
    for (float x : s2_) check_finite(x, "an observation");
    // Store (s_t, a_t, r_t, s_{t+1}) in R
    replay.add(p_.observation.data(), a_.data(), r.reward, s2_.data(), r.terminated);
    ++p_.total_steps;
    return r;
  }

  // After a step: whether the agent updates, and whether its actor and targets do too. With warmup_steps
  // W, updates follow step t (0-based) for t > W, as CleanRL's `global_step > learning_starts`; the
  // actor's, on the steps t with t % policy_frequency == 0.
  bool updates_now(const ReplayBuffer& replay) const {
    if (warming_up() || replay.size() < config_.batch_size) return false;
    return config_.warmup_steps == 0 || p_.total_steps - 1 > config_.warmup_steps;
  }
  bool actor_updates_now() const { return (p_.total_steps - 1) % config_.policy_frequency == 0; }

  // After the update: the step's return, the next state, and the end of the episode (its record; the
  // test and checkpoint that may follow wait in ending_ for run_group: test_due(), run_test(), end_pending()).
  void after_step(const StepResult& r, Agents& agents) {
    p_.episode_return += r.reward;
    ++p_.episode_length;
    p_.observation.swap(s2_);
    if (r.terminated || r.truncated) end_episode(agents);
    else if (config_.total_timesteps > 0 && budget_spent()) end_of_steps();
  }

  void save_checkpoint(Agents& agents) {
    last_checkpoint_ = write_checkpoint((fs::path(files_.dir()) / "checkpoints").string(), p_.total_steps,
                                        checkpoint_parts(agents), config_.keep_checkpoints);
  }
  void load_checkpoint(const std::string& file, Agents& agents, const torch::Device& device) {
    loading_from_ = file;
    read_checkpoint(file, checkpoint_parts(agents), device);
    last_checkpoint_ = file;
  }

  TrainResult stopped_result(int signal) const {
    TrainResult r;
    r.run_dir = files_.dir();
    r.total_steps = p_.total_steps;
    r.episodes = std::max(0, training_episode());
    r.stopped_by_signal = signal;
    return r;
  }

  TrainResult finish(Agents& agents, const std::string& device) {
    TrainResult result;
    result.run_dir = files_.dir();
    result.total_steps = p_.total_steps;
    result.episodes = training_episode();  // complete training episodes
    result.wall_seconds = wall_seconds();
    const std::int64_t warmup = std::max<std::int64_t>(p_.warmup_steps, std::min<std::int64_t>(p_.total_steps, config_.warmup_steps));
    result.steps_per_second = static_cast<double>(p_.total_steps - std::max(steps_at_start_, warmup)) /
                              std::max(seconds_since(session_start_), 1e-9);
    if (!p_.final_returns.empty()) {
      const Summary s = summarize(p_.final_returns);
      result.final_test_mean = s.mean;
      result.final_test_std = s.std;
    }
    RunSummary summary{config_.env, config_.noise, config_.seed, result.episodes, p_.total_steps,
                       p_.final_returns, result.final_test_mean, result.final_test_std, result.wall_seconds,
                       result.steps_per_second, device, config_.threads};
    summary.blas = build_info().blas_at_runtime;
    if (p_.best_after_episode >= 0) {
      summary.best_test_mean = p_.best_test_mean;
      summary.best_after_episode = p_.best_after_episode;
      summary.best_total_steps = p_.best_total_steps;
    }
    files_.finish(agents.agent(index_), actions_,
                  policy_metadata(config_, env_->spec(), p_.total_steps, result.episodes, result.final_test_mean),
                  summary);
    return result;
  }

 private:
  void end_episode(Agents& agents) {
    p_.in_episode = false;
    const int k = training_episode();
    ++p_.episode;
    if (k < 0) {  // a warm-up episode ends
      p_.warmup_steps = p_.total_steps;
      return;
    }
    EpisodeRecord record{k, p_.total_steps, p_.episode_return, p_.episode_length, p_.eps,
                         agents.take_update_stats(index_), wall_seconds()};
    check_finite(record.episode_return, "the episode return");
    if (record.stats.updates > 0) {
      check_finite(record.stats.critic_loss, "the critic loss");
      check_finite(record.stats.actor_loss, "the actor loss");
    }
    files_.record_episode(record);
    const bool last = budget_spent();
    const bool test = last ? final_test_episodes() > 0
                           : config_.test_episodes > 0 && config_.test_every > 0 && (k + 1) % config_.test_every == 0;
    ending_ = Ending{record, k, test, last || (config_.checkpoint_every > 0 && (k + 1) % config_.checkpoint_every == 0)};
  }

  // The step budget ran out mid-episode: the final test and checkpoint; the episode stays unrecorded.
  void end_of_steps() { ending_ = Ending{std::nullopt, training_episode() - 1, final_test_episodes() > 0, true}; }
  // The final evaluation's episode count: final_test_episodes where set, else test_episodes.
  int final_test_episodes() const {
    return config_.final_test_episodes > 0 ? config_.final_test_episodes : config_.test_episodes;
  }

 public:
  bool test_due() const { return ending_ && ending_->test; }

  // mu(s) without noise is tested through the TorchScript policy that actor.pt would hold (the same ops,
  // and the same graph executor's rewrites of them, as `ddpg eval`), its clip and scaling included.
  // Exported one run at a time: a group's agents pass through one CPU agent.
  void export_test_policy(Agents& agents) {
    test_policy_.emplace(Policy::of_actor(
        agents.agent(index_).actor(), actions_,
        policy_metadata(config_, env_->spec(), p_.total_steps, ending_->after_episode + 1, 0.0)));
  }

  // The test episodes, on the separate test env, from the same starts every time. They touch only this
  // run's env, policy and files, so run_group runs the due tests of a group's runs side by side.
  void run_test(const TrainObserver& observer) {
    Policy& exported = *test_policy_;
    const ActionFn policy = [&](const float* s, double* env_action) { exported.act(s, env_action); };
    p_.final_returns.clear();
    const int episodes = budget_spent() ? final_test_episodes() : config_.test_episodes;
    for (int i = 0; i < episodes; ++i) {
      RolloutOptions watch;
      if (observer.watch_test_episode) watch.on_step = observer.watch_test_episode(index_, ending_->after_episode, i);
      const EpisodeResult e = rollout(*test_env_, test_episode_seed(config_.seed, i), policy, watch);
      files_.record_test_episode(ending_->after_episode, p_.total_steps, i, e);
      p_.final_returns.push_back(e.total_reward);
    }
    test_policy_.reset();
  }

  // What follows an episode's end and its test, in order: the best policy kept, the checkpoint, the observer.
  void end_pending(Agents& agents, const TrainObserver& observer) {
    if (!ending_) return;
    const Ending e = *ending_;
    ending_.reset();
    if (e.test) keep_if_best(e.after_episode, agents);
    if (e.checkpoint) save_checkpoint(agents);
    if (e.record && observer.on_episode) observer.on_episode(index_, *e.record);
  }

 private:
  // keep_best: this policy is kept when its test mean beats every earlier one (the first always does).
  void keep_if_best(int after_episode, Agents& agents) {
    if (!config_.keep_best || p_.final_returns.empty()) return;
    const double mean = summarize(p_.final_returns).mean;
    if (p_.best_after_episode >= 0 && !(mean > p_.best_test_mean)) return;
    p_.best_test_mean = mean;
    p_.best_after_episode = after_episode;
    p_.best_total_steps = p_.total_steps;
    files_.save_best(agents.agent(index_), actions_,
                     policy_metadata(config_, env_->spec(), p_.total_steps, after_episode + 1, mean));
  }

  std::vector<CheckpointPart> checkpoint_parts(Agents& agents) {
    ReplayBuffer& replay = agents.replay(index_);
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
           if (p.observation.size() != env_->observation_size())
             throw Error("the checkpoint's observation has the wrong size");
           p_ = std::move(p);
           wall_before_ = p_.wall_seconds;
           t0_ = Clock::now();
         }},
        agents.agent_part(index_),
        {"replay", [&replay](torch::serialize::OutputArchive& a) { replay.save(a); },
         [&replay](torch::serialize::InputArchive& a) { replay.load(a); }},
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

  void check_finite(double value, const char* what) const {
    if (std::isfinite(value)) return;
    const std::string where = warming_up() ? fmt::format("warm-up episode {}", p_.episode)
                                           : fmt::format("training episode {}", training_episode());
    throw Error(fmt::format("training stopped: {} became {} in {} at env step {}; {}", what, value, where,
                            p_.total_steps + 1,
                            last_checkpoint_.empty() ? "no checkpoint was written yet"
                                                     : "the last good checkpoint is " + last_checkpoint_));
  }
  double wall_seconds() const { return wall_before_ + seconds_since(t0_); }

  int index_;
  Config config_;
  RunDirectory files_;
  std::unique_ptr<Env> env_, test_env_;
  ActionMap actions_;
  std::unique_ptr<ExplorationNoise> noise_;
  EpsilonSchedule eps_schedule_;
  Rng warmup_rng_, noise_rng_, sampling_rng_;
  Progress p_;
  double wall_before_ = 0;  // wall seconds of earlier sessions of this run
  Clock::time_point t0_ = Clock::now(), session_start_ = Clock::now();
  std::int64_t steps_at_start_ = 0;
  std::string last_checkpoint_, loading_from_;
  // An episode's end (none: the step budget ran out mid-episode) and what follows it.
  struct Ending {
    std::optional<EpisodeRecord> record;
    int after_episode;
    bool test, checkpoint;
  };
  std::optional<Ending> ending_;
  std::optional<Policy> test_policy_;
  std::vector<float> s2_, mu_, a_;
  std::vector<double> env_a_, n_;
};

// The due tests of a group's runs, on up to `workers` threads: the agents do not change meanwhile, and
// each test touches only its own run (a watched test, `ddpg train --watch`, runs alone).
void run_due_tests(std::vector<std::unique_ptr<Run>>& runs, const std::vector<int>& active, Agents& agents,
                   const TrainObserver& observer, int workers) {
  std::vector<Run*> due;
  for (int k : active)
    if (Run& run = *runs[static_cast<std::size_t>(k)]; run.test_due()) {
      run.export_test_policy(agents);
      due.push_back(&run);
    }
  const auto n = static_cast<std::size_t>(observer.watch_test_episode ? 1 : std::max(1, workers));
  if (due.size() <= 1 || n == 1) {
    for (Run* run : due) run->run_test(observer);
    return;
  }
  std::atomic<std::size_t> next{0};
  std::vector<std::exception_ptr> failed(std::min(n, due.size()));
  std::vector<std::thread> threads;
  for (std::size_t t = 0; t < failed.size(); ++t)
    threads.emplace_back([&, t] {
      try {
        for (std::size_t i; (i = next++) < due.size();) due[i]->run_test(observer);
      } catch (...) {
        failed[t] = std::current_exception();
        next = due.size();  // the others stop after their current test
      }
    });
  for (auto& t : threads) t.join();
  for (const auto& e : failed)
    if (e) std::rethrow_exception(e);
}

// Threads for a group's tests: the run's own `threads` on the CPU; on a GPU the host's cores, which
// are otherwise idle there (a group's serial tests took most of its time on an H100 host, BENCHMARKS.md).
int test_threads(const Config& c, const torch::Device& device) {
  if (device.is_cpu()) return c.threads;
  return std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

// Algorithm 1 for every run of a group at once: each step, the runs act (their
// agents' mu together), step their own envs, store, and the agents that are
// past their warm-up update together.
// Runs marked `done` (finished with their final files) are left alone.
std::vector<TrainResult> run_group(std::vector<std::unique_ptr<Run>>& runs, Agents& agents, const std::string& device,
                                   const std::vector<bool>& done, const TrainOptions& options) {
  std::vector<TrainResult> results(runs.size());
  const int workers = runs.empty() ? 1 : test_threads(runs.front()->config(), torch::Device(device));
  std::vector<int> active, acting, updating;
  auto finish = [&](int k) {
    results[static_cast<std::size_t>(k)] = runs[static_cast<std::size_t>(k)]->finish(agents, device);
    if (options.observer.on_run_finished) options.observer.on_run_finished(k, results[static_cast<std::size_t>(k)]);
  };
  for (std::size_t k = 0; k < runs.size(); ++k) {
    if (done[k]) continue;
    runs[k]->start_session();
    // A run that stopped after its last checkpoint but before its final files writes them now.
    if (runs[k]->complete()) finish(static_cast<int>(k));
    else active.push_back(static_cast<int>(k));
  }
  std::vector<const float*> s;
  std::vector<float*> mu;
  std::vector<Rng*> sampling;
  std::vector<StepResult> stepped(runs.size());
  std::vector<bool> actor_updating;
  while (!active.empty()) {
    // Select a_t = mu(s_t) + eps_k N_t: mu of every run past its warm-up, together
    acting.clear(), s.clear(), mu.clear();
    for (int k : active) {
      Run& run = *runs[static_cast<std::size_t>(k)];
      run.begin_episode_if_needed();
      if (run.warming_up()) continue;
      acting.push_back(k);
      s.push_back(run.observation());
      mu.push_back(run.mu());
    }
    if (!acting.empty()) agents.act(acting, s, mu);
    // Execute a_t, observe r_t and s_{t+1}, store the transition: each run in its own env
    updating.clear(), sampling.clear(), actor_updating.clear();
    for (int k : active) {
      Run& run = *runs[static_cast<std::size_t>(k)];
      stepped[static_cast<std::size_t>(k)] = run.step(agents.replay(k));
      if (run.updates_now(agents.replay(k))) {
        updating.push_back(k);
        sampling.push_back(&run.sampling_rng());
        actor_updating.push_back(run.actor_updates_now());
      }
    }
    // Sample a minibatch for each; update critics, actors and targets
    if (!updating.empty()) agents.update(updating, sampling, actor_updating);
    for (int k : active) runs[static_cast<std::size_t>(k)]->after_step(stepped[static_cast<std::size_t>(k)], agents);
    // Test mu without noise where an episode's end asks for it; then checkpoint, and finish the runs done
    run_due_tests(runs, active, agents, options.observer, workers);
    std::vector<int> still;
    for (int k : active) {
      Run& run = *runs[static_cast<std::size_t>(k)];
      run.end_pending(agents, options.observer);
      if (run.complete()) finish(k);
      else still.push_back(k);
    }
    active.swap(still);

    if (options.stop_signal && options.stop_signal->load() != 0) {
      for (int k : active) {
        runs[static_cast<std::size_t>(k)]->save_checkpoint(agents);
        results[static_cast<std::size_t>(k)] = runs[static_cast<std::size_t>(k)]->stopped_result(options.stop_signal->load());
      }
      break;
    }
  }
  return results;
}

std::unique_ptr<Agents> make_agents(const std::vector<Config>& configs, const torch::Device& device, bool group,
                                    const TrainObserver& observer) {
  const auto env = make_env(configs.front().env);
  const auto obs = static_cast<std::int64_t>(env->observation_size()), act = static_cast<std::int64_t>(env->action_size());
  if (group && configs.size() > 1 && observer.on_warning) {
    const UpdateChoice choice = choose_update(configs.front(), device, /*group=*/true);
    if (choice.path != UpdatePath::kBatched)
      observer.on_warning(0, choice.why.substr(0, choice.why.find(';')) + "; each run trains on its own, one after another");
  }
  return std::make_unique<Agents>(configs, obs, act, device, group, observer);  // each agent from its own seed's stream
}

void warn_skipped(const TrainObserver& observer, int run, const CheckpointSearch& found) {
  if (observer.on_warning)
    for (const auto& p : found.problems) observer.on_warning(run, "skipping " + p);
}

TrainResult train_one(const Config& config, const std::string& run_dir, bool resuming, const TrainOptions& options) {
  const torch::Device device = resolve_device(config.device);
  auto agents = make_agents({config}, device, /*group=*/false, options.observer);
  std::vector<std::unique_ptr<Run>> runs;
  if (!resuming) {
    runs.push_back(std::make_unique<Run>(0, config, RunDirectory::create(run_dir, config)));
    return run_group(runs, *agents, device.str(), {false}, options).front();
  }
  runs.push_back(std::make_unique<Run>(0, config, RunDirectory::reopen(run_dir)));
  const CheckpointSearch found = find_latest_checkpoint((fs::path(run_dir) / "checkpoints").string());
  warn_skipped(options.observer, 0, found);
  if (!found.latest) throw Error("cannot resume '" + run_dir + "': no valid checkpoint in its checkpoints/");
  runs.front()->load_checkpoint(*found.latest, *agents, device);
  if (options.observer.on_resume) options.observer.on_resume(0, *found.latest);
  // Complete but without summary.json: stopped after the last checkpoint; run_group() then only writes the final files.
  std::error_code ec;
  if (runs.front()->complete() && fs::exists(fs::path(run_dir) / "summary.json", ec)) {
    TrainResult done;
    done.run_dir = run_dir;
    done.already_complete = true;
    return done;
  }
  runs.front()->write_config();
  return run_group(runs, *agents, device.str(), {false}, options).front();
}

}  // namespace

void check_group_fits(const Config& c, std::int64_t runs, std::int64_t replay_transitions) {
  const torch::Device device = resolve_device(c.device);
  const auto env = make_env(c.env);
  const auto obs = static_cast<std::int64_t>(env->observation_size()), act = static_cast<std::int64_t>(env->action_size());
  auto gb = [](std::int64_t bytes) { return fmt::format("{:.1f} GB", static_cast<double>(bytes) / 1e9); };
  const std::int64_t on_device = BatchedDDPG::device_bytes(c, obs, act, runs);
  // The replay rows (s, a, r, s', terminal as float32), the pinned minibatches, and per run its
  // envs, noise, CSV writers and bookkeeping: 64 KB, measured as a few KB and kept generous.
  const std::int64_t row = (2 * obs + act + 2) * 4;
  std::int64_t on_host = replay_transitions * row + runs * (c.batch_size * row + 64 * 1024);
  if (device.is_cpu()) on_host += on_device;
  const std::string what = fmt::format("a group of {} runs ({}, {})", runs, c.env, c.preset);
  const std::int64_t host = host_memory_available();
  if (host >= 0 && on_host > host)
    throw UsageError(fmt::format("{} needs about {} of host memory{}, and this machine has {} available: train fewer "
                                 "runs at once",
                                 what, gb(on_host),
                                 device.is_cpu() ? "" : fmt::format(" for its replay memory ({} transitions)", replay_transitions),
                                 gb(host)));
  if (!device.is_cpu()) {
    const std::int64_t free = device_memory_free(device);
    if (free >= 0 && on_device > free)
      throw UsageError(fmt::format("{} needs about {} on {}, which has {} free: train fewer runs at once", what,
                                   gb(on_device), device.str(), gb(free)));
  }
  // Each run keeps episodes.csv, eval.csv and its directory's lock open while the group trains.
  rlimit files{};
  if (::getrlimit(RLIMIT_NOFILE, &files) == 0 && files.rlim_cur != RLIM_INFINITY) {
    const auto needed = static_cast<rlim_t>(3 * runs + 256);
    if (needed > files.rlim_cur && needed <= files.rlim_max) {
      files.rlim_cur = needed;  // raise the soft limit as far as needed, up to the hard one
      ::setrlimit(RLIMIT_NOFILE, &files);
    } else if (needed > files.rlim_cur) {
      throw UsageError(fmt::format("{} keeps about {} files open, and this process may open {} (ulimit -n): train "
                                   "fewer runs at once",
                                   what, needed, files.rlim_max));
    }
  }
}

namespace {
// The group keys (BatchedDDPG::shared_keys) in which two configs differ, as "key (a vs b), ...".
std::string group_differences(const Config& a, const Config& b) {
  std::string out;
  for (const auto& k : BatchedDDPG::shared_keys())
    if (value_text(a, k) != value_text(b, k))
      out += fmt::format("{}{} ({} vs {})", out.empty() ? "" : ", ", k, value_text(a, k), value_text(b, k));
  return out;
}
}  // namespace

std::string group_key(const Config& c) {
  std::string key;
  for (const auto& k : BatchedDDPG::shared_keys()) key += k + "=" + value_text(c, k) + "\n";
  return key;
}

TrainResult train(const Config& config, const std::string& run_dir, const TrainOptions& options) {
  validate(config, "config");
  configure_runtime(config.threads);
  resolve_device(config.device);  // fail before touching the directory
  create_run_directory(run_dir);
  const DirectoryLock lock(run_dir, "run directory");
  return train_one(config, run_dir, false, options);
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
  return train_one(config, run_dir, true, options);
}

std::vector<TrainResult> train_group(const std::vector<GroupRun>& group, const TrainOptions& options) {
  if (group.empty()) throw UsageError("a group needs at least one run");
  std::int64_t replay_transitions = 0;
  for (const auto& r : group) {
    validate(r.config, r.dir);
    if (group_key(r.config) != group_key(group.front().config))
      throw UsageError(fmt::format("runs '{}' and '{}' cannot train as one group: they differ in what the update "
                                   "shares: {}",
                                   group.front().dir, r.dir, group_differences(group.front().config, r.config)));
    replay_transitions += r.config.buffer_size;
  }
  check_group_fits(group.front().config, static_cast<std::int64_t>(group.size()), replay_transitions);
  configure_runtime(group.front().config.threads);
  const torch::Device device = resolve_device(group.front().config.device);
  std::vector<Config> configs;
  for (const auto& r : group) configs.push_back(r.config);
  // Each run's directory: locked for the whole group, then started, resumed or left as finished.
  std::vector<std::unique_ptr<DirectoryLock>> locks;
  std::vector<std::unique_ptr<Run>> runs;
  std::vector<std::string> latest(group.size());
  for (std::size_t k = 0; k < group.size(); ++k) {
    const auto& r = group[k];
    std::error_code ec;
    const bool exists = fs::exists(fs::path(r.dir) / "config.toml", ec);
    if (exists) {
      const CheckpointSearch found = find_latest_checkpoint((fs::path(r.dir) / "checkpoints").string());
      warn_skipped(options.observer, static_cast<int>(k), found);
      if (found.latest) latest[k] = *found.latest;
    }
    if (latest[k].empty()) {  // never started, or stopped before its first checkpoint
      if (fs::exists(r.dir, ec)) remove_tree(r.dir);
      create_run_directory(r.dir);
    } else {
      refuse_changes(load_run_config(r.dir), r.config, "'" + r.dir + "'");
    }
    locks.push_back(std::make_unique<DirectoryLock>(r.dir, "run directory"));
    runs.push_back(std::make_unique<Run>(static_cast<int>(k), r.config,
                                         latest[k].empty() ? RunDirectory::create(r.dir, r.config)
                                                           : RunDirectory::reopen(r.dir)));
  }
  auto agents = make_agents(configs, device, /*group=*/true, options.observer);
  std::vector<bool> done(group.size(), false);
  for (std::size_t k = 0; k < group.size(); ++k) {
    if (latest[k].empty()) continue;
    runs[k]->load_checkpoint(latest[k], *agents, device);
    if (options.observer.on_resume) options.observer.on_resume(static_cast<int>(k), latest[k]);
    std::error_code ec;
    done[k] = runs[k]->complete() && fs::exists(fs::path(group[k].dir) / "summary.json", ec);
    if (!done[k]) runs[k]->write_config();
  }
  auto results = run_group(runs, *agents, device.str(), done, options);
  for (std::size_t k = 0; k < group.size(); ++k)
    if (done[k]) {
      results[k].run_dir = group[k].dir;
      results[k].already_complete = true;
    }
  return results;
}

}  // namespace ddpg
