#include "run.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "ddpg/agent/cpu_engine.h"
#include "ddpg/base/errors.h"
#include "ddpg/base/seeding.h"
#include "ddpg/base/statistics.h"
#include "ddpg/envs/registry.h"
#include "ddpg/policy/rollout.h"
#include "ddpg/train/build_info.h"
#include "ddpg/train/probe.h"

namespace ddpg {
namespace {

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

}  // namespace

Run::Run(int index, const Config& config, RunDirectory files)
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

// The budget: total_timesteps env steps (ending mid-episode, as CleanRL's loop), else episodes.
bool Run::budget_spent() const {
  return config_.total_timesteps > 0 ? p_.total_steps >= config_.total_timesteps
                                     : p_.episode >= config_.warmup_episodes + config_.episodes;
}

void Run::start_session() {
  session_start_ = Clock::now();
  steps_at_start_ = p_.total_steps;
}

void Run::begin_episode_if_needed() {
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
StepResult Run::step(ReplayBuffer& replay) {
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
  keep_for_probe(r);
  ++p_.total_steps;
  return r;
}

// After a step: whether the agent updates, and whether its actor and targets do too. With warmup_steps
// W, updates follow step t (0-based) for t > W, as CleanRL's `global_step > learning_starts`; the
// actor's, on the steps t with t % policy_frequency == 0.
bool Run::updates_now(const ReplayBuffer& replay) const {
  if (warming_up() || replay.size() < config_.batch_size) return false;
  return config_.warmup_steps == 0 || p_.total_steps - 1 > config_.warmup_steps;
}

// After the update: the step's return, the next state, and the end of the episode (its record; the
// test and checkpoint that may follow wait in ending_ for run_group: test_due(), run_test(), end_pending()).
void Run::after_step(const StepResult& r, Agents& agents) {
  p_.episode_return += r.reward;
  ++p_.episode_length;
  p_.observation.swap(s2_);
  if (r.terminated || r.truncated) end_episode(agents);
  else if (config_.total_timesteps > 0 && budget_spent()) end_of_steps();
  // test_every_steps: a test at this step's count, with the episode's end where both fall on it (at the
  // budget's end, the final test stands for it).
  if (config_.test_every_steps > 0 && config_.test_episodes > 0 && p_.total_steps % config_.test_every_steps == 0) {
    if (!ending_) ending_ = Ending{std::nullopt, training_episode() - 1, true, false};
    else if (!budget_spent()) ending_->test = true;
  }
}

TrainResult Run::stopped_result(int signal) const {
  TrainResult r;
  r.run_dir = files_.dir();
  r.total_steps = p_.total_steps;
  r.episodes = std::max(0, training_episode());
  r.stopped_by_signal = signal;
  return r;
}

TrainResult Run::finish(Agents& agents, const std::string& device) {
  settle_test(/*wait=*/true);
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
  // From a copy of the agent, on the writer: summary.json, which says the run is finished, comes last.
  auto agent = agents.copy_of_agent(index_);
  auto metadata = policy_metadata(config_, env_->spec(), p_.total_steps, result.episodes, result.final_test_mean);
  write([this, agent, metadata, summary] { files_.finish(*agent, actions_, metadata, summary); });
  return result;
}

void Run::write(std::function<void()> job) {
  if (writer_) writer_->post(std::move(job));
  else job();
}

void Run::end_episode(Agents& agents) {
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
  if (!probe_.empty()) files_.record_probe(k, p_.total_steps, probe_critic(agents.agent(index_), probe_));
  const bool last = budget_spent();
  const bool test = last ? final_test_episodes() > 0
                         : config_.test_episodes > 0 && config_.test_every > 0 && (k + 1) % config_.test_every == 0;
  ending_ = Ending{record, k, test, last || (config_.checkpoint_every > 0 && (k + 1) % config_.checkpoint_every == 0)};
}

// The final evaluation's episode count: final_test_episodes where set, else test_episodes.
int Run::final_test_episodes() const {
  return config_.final_test_episodes > 0 ? config_.final_test_episodes : config_.test_episodes;
}

// test_actor = exported: mu(s) without noise is tested through the TorchScript policy that actor.pt
// would hold (the same ops, and the same graph executor's rewrites of them, as `ddpg eval`), its clip
// and scaling included. Exported one run at a time: a group's agents pass through one CPU agent.
void Run::export_test_policy(Agents& agents) {
  test_policy_.emplace(Policy::of_actor(
      agents.agent(index_).actor(), actions_,
      policy_metadata(config_, env_->spec(), p_.total_steps, ending_->after_episode + 1, 0.0)));
}

// The test episodes, on the separate test env, from the same starts every time. They touch only this
// run's env, policy and files, so run_group runs the due tests of a group's runs side by side.
void Run::run_test(const TrainObserver& observer) {
  for (Test test(*this, observer); !test.done();) test.step_exported();
  test_policy_.reset();
}

// The same episodes as run_test's, played by a job, through a CPU copy of the agent as it is now: its
// actor computed by the CPU engine's layers (the exported policy's ops up to float rounding, at a
// fraction of a TorchScript call's cost a step), or, in a build without the engine, the exported
// policy. The Test is made here (it begins its first episode on the test env); then only the job
// touches it, the copy and the test env until settle_test().
void Run::start_background_test(Agents& agents, BackgroundJobs& jobs) {
  static const TrainObserver kNoWatch;  // a watched test runs in the loop (`ddpg train --watch`)
  auto b = std::make_unique<BackgroundTest>();
  b->after_episode = ending_->after_episode;
  b->total_steps = p_.total_steps;
  b->agent = agents.copy_of_agent(index_);
  b->test = std::make_unique<Test>(*this, kNoWatch, 1, &b->results);
  if (CpuEngine::declines(b->agent->actor()->spec, b->agent->critic()->spec, torch::kCPU).empty()) {
    b->done = jobs.post([test = b->test.get(), actor = std::make_shared<cpu::Mlp>(*b->agent->actor(), false)] {
      while (!test->done()) {
        actor->forward_one(test->observation(0), test->mu(0));
        test->step_with_mu(0);
        test->settle();
      }
    });
  } else {
    export_test_policy(agents);
    b->done = jobs.post([test = b->test.get()] {
      while (!test->done()) test->step_exported();
    });
  }
  background_ = std::move(b);
  ending_->background = true;
}

// A test episode ended: its eval row (at the step its test was due) and its place in the final returns.
void Run::record_test_episode(int after_episode, std::int64_t total_steps, int i, const EpisodeResult& e) {
  files_.record_test_episode(after_episode, total_steps, i, e);
  p_.final_returns.push_back(e.total_reward);
}

void Run::settle_test(bool wait) {
  if (!background_) return;
  if (!wait && background_->done.wait_for(std::chrono::seconds(0)) != std::future_status::ready) return;
  const std::unique_ptr<BackgroundTest> b = std::move(background_);
  b->done.get();  // the job's failure, if any, is the loop's
  test_policy_.reset();
  p_.final_returns.clear();
  for (std::size_t i = 0; i < b->results.size(); ++i)
    record_test_episode(b->after_episode, b->total_steps, static_cast<int>(i), b->results[i]);
  keep_if_best(b->after_episode, b->total_steps, [&] { return b->agent; });
}

Env& Run::test_env(int lane) {
  if (lane == 0) return *test_env_;
  while (static_cast<int>(lane_envs_.size()) < lane) lane_envs_.push_back(make_env(config_.env));
  return *lane_envs_[static_cast<std::size_t>(lane - 1)];
}

Run::Test::Test(Run& run, const TrainObserver& observer, int lanes, std::vector<EpisodeResult>* into)
    : run_(run),
      observer_(observer),
      into_(into),
      episodes_(run.budget_spent() ? run.final_test_episodes() : run.config_.test_episodes) {
  const auto n = static_cast<std::size_t>(std::max(1, std::min(lanes, episodes_)));
  watch_.resize(n);
  episode_.resize(n);
  index_.assign(n, -1);
  mu_.assign(n, std::vector<float>(run.actions_.size()));
  a_.assign(n, std::vector<float>(run.actions_.size()));
  ended_.resize(static_cast<std::size_t>(std::max(0, episodes_)));
  if (!into_) run_.p_.final_returns.clear();
  for (int lane = 0; lane < static_cast<int>(n); ++lane) begin(lane);
}

void Run::Test::begin(int lane) {
  const auto l = static_cast<std::size_t>(lane);
  episode_[l].reset();
  if (begun_ >= episodes_) return;
  const int i = begun_++;
  index_[l] = i;
  watch_[l] = {};
  if (observer_.watch_test_episode)
    watch_[l].on_step = observer_.watch_test_episode(run_.index_, run_.ending_->after_episode, i);
  episode_[l].emplace(run_.test_env(lane), test_episode_seed(run_.config_.seed, i), watch_[l]);
}

// Through the group's actor: the exported policy's clip and scaling, as ActionMap computes them.
void Run::Test::step_with_mu(int lane) {
  const auto l = static_cast<std::size_t>(lane);
  run_.actions_.exploit(mu_[l].data(), a_[l].data());
  run_.actions_.to_env(a_[l].data(), episode_[l]->action());
  episode_[l]->step();
}

void Run::Test::step_exported() {
  run_.test_policy_->act(episode_[0]->observation(), episode_[0]->action());
  episode_[0]->step();
  settle();
}

void Run::Test::settle() {
  for (int lane = 0; lane < lanes(); ++lane) {
    const auto l = static_cast<std::size_t>(lane);
    if (!episode_[l] || !episode_[l]->over()) continue;
    ended_[static_cast<std::size_t>(index_[l])] = episode_[l]->result();
    begin(lane);
  }
  for (; recorded_ < episodes_ && ended_[static_cast<std::size_t>(recorded_)]; ++recorded_) {
    const EpisodeResult& e = *ended_[static_cast<std::size_t>(recorded_)];
    if (into_)
      into_->push_back(e);
    else
      run_.record_test_episode(run_.ending_->after_episode, run_.p_.total_steps, recorded_, e);
    ended_[static_cast<std::size_t>(recorded_)].reset();
  }
}

// What follows an episode's end and its test, in order: the best policy kept, the checkpoint, the observer.
void Run::end_pending(Agents& agents, const TrainObserver& observer) {
  if (!ending_) return;
  const Ending e = *ending_;
  ending_.reset();
  if (e.test && !e.background) keep_if_best(e.after_episode, p_.total_steps, [&] { return agents.copy_of_agent(index_); });
  if (e.checkpoint) save_checkpoint(agents);  // after this step's test, if it plays on
  if (e.record && observer.on_episode) observer.on_episode(index_, *e.record);
}

// keep_best: this policy is kept when its test mean beats every earlier one (the first always does).
void Run::keep_if_best(int after_episode, std::int64_t total_steps,
                       const std::function<std::shared_ptr<const AgentState>()>& tested) {
  if (!config_.keep_best || p_.final_returns.empty()) return;
  const double mean = summarize(p_.final_returns).mean;
  if (p_.best_after_episode >= 0 && !(mean > p_.best_test_mean)) return;
  p_.best_test_mean = mean;
  p_.best_after_episode = after_episode;
  p_.best_total_steps = total_steps;
  auto agent = tested();
  auto metadata = policy_metadata(config_, env_->spec(), total_steps, after_episode + 1, mean);
  write([this, agent, metadata] { files_.save_best(*agent, actions_, metadata); });
}

void Run::check_finite(double value, const char* what) const {
  if (std::isfinite(value)) return;
  const std::string where = warming_up() ? fmt::format("warm-up episode {}", p_.episode)
                                         : fmt::format("training episode {}", training_episode());
  throw Error(fmt::format("training stopped: {} became {} in {} at env step {}; {}", what, value, where,
                          p_.total_steps + 1,
                          last_checkpoint_.empty() ? "no checkpoint was written yet"
                                                   : "the last good checkpoint is " + last_checkpoint_));
}

// critic_probe: the first transitions stored, kept as they were stored, as minibatch rows.
void Run::keep_for_probe(const StepResult& r) {
  const auto width = static_cast<std::size_t>(minibatch_row_size(env_->observation_size(), env_->action_size()));
  if (probe_.size() >= static_cast<std::size_t>(config_.critic_probe) * width) return;
  probe_.insert(probe_.end(), p_.observation.begin(), p_.observation.end());
  probe_.insert(probe_.end(), a_.begin(), a_.end());
  probe_.push_back(static_cast<float>(r.reward));
  probe_.insert(probe_.end(), s2_.begin(), s2_.end());
  probe_.push_back(r.terminated ? 1.0f : 0.0f);
}

// The step budget ran out mid-episode: the final test and checkpoint; the episode stays unrecorded.
void Run::end_of_steps() { ending_ = Ending{std::nullopt, training_episode() - 1, final_test_episodes() > 0, true}; }

double Run::wall_seconds() const { return wall_before_ + seconds_since(t0_); }

}  // namespace ddpg
