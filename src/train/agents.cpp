#include "agents.h"

#include <stdexcept>

#include "ddpg/envs/registry.h"

namespace ddpg {
namespace {

// A capture given up is the observer's warning (the group's, not one run's).
GraphOptions graph_options(const TrainObserver& observer) {
  GraphOptions g;
  if (observer.on_warning) g.warn = [w = observer.on_warning](const std::string& m) { w(0, m); };
  return g;
}

}  // namespace

Agents::Agents(const std::vector<Config>& configs, std::int64_t obs, std::int64_t act, torch::Device device,
               bool group, const TrainObserver& observer)
    : update_(make_update(configs, obs, act, device, group, graph_options(observer))),
      configs_(configs),
      device_(device),
      graphs_(graph_options(observer)),
      regroups_(group && configs.front().regroup_tail &&
                choose_update(configs.front(), device, /*group=*/true).path == UpdatePath::kBatched),
      obs_(obs),
      act_(act),
      batch_size_(configs.front().batch_size) {
  for (const auto& c : configs)
    replays_.push_back(std::make_unique<ReplayBuffer>(c.buffer_size, obs, act, c.replay_with_replacement));
  for (std::size_t k = 0; k < configs.size(); ++k) slots_.push_back(static_cast<std::int64_t>(k));
  Config cpu = configs.front();
  cpu.device = "cpu";
  loading_ = blank_state(cpu, obs, act, torch::kCPU);
  size_rows();
}

// The per-agent host rows, for the update's number of agents.
void Agents::size_rows() {
  obs_rows_.assign(static_cast<std::size_t>(update_->size() * obs_), 0.0f);
  mu_rows_.assign(static_cast<std::size_t>(update_->size() * act_), 0.0f);
  updating_.assign(static_cast<std::size_t>(update_->size()), false);
  actor_updating_.assign(static_cast<std::size_t>(update_->size()), false);
}

std::int64_t Agents::slot(int k) const {
  const std::int64_t s = slots_.at(static_cast<std::size_t>(k));
  if (s < 0) throw std::logic_error("Agents: run " + std::to_string(k) + " left the group when it regrouped");
  return s;
}

void Agents::regroup(const std::vector<int>& keep) {
  if (!regroups_) throw std::logic_error("Agents::regroup: not a batched group");
  std::vector<std::unique_ptr<AgentState>> states;
  std::vector<const AgentState*> views;
  for (int k : keep) {
    Config cpu = configs_[static_cast<std::size_t>(k)];  // its own lr and tau, which BatchedDDPG reads
    cpu.device = "cpu";
    states.push_back(blank_state(cpu, obs_, act_, torch::kCPU));
    states.back()->assign(update_->agent(slot(k)));
    views.push_back(states.back().get());
  }
  update_ = make_batched_update(views, device_, graphs_);
  std::fill(slots_.begin(), slots_.end(), -1);
  for (std::size_t i = 0; i < keep.size(); ++i) slots_[static_cast<std::size_t>(keep[i])] = static_cast<std::int64_t>(i);
  size_rows();
}

void Agents::act(const std::vector<int>& who, const std::vector<const float*>& s, const std::vector<float*>& mu) {
  for (std::size_t i = 0; i < who.size(); ++i) std::copy_n(s[i], obs_, obs_rows_.data() + slot(who[i]) * obs_);
  update_->act(obs_rows_.data(), mu_rows_.data());
  for (std::size_t i = 0; i < who.size(); ++i) std::copy_n(mu_rows_.data() + slot(who[i]) * act_, act_, mu[i]);
}

void Agents::act(const std::vector<int>& who, const std::vector<int>& lane, int lanes,
                 const std::vector<const float*>& s, const std::vector<float*>& mu) {
  const std::int64_t rows = lanes;
  // Lanes no run plays now keep whatever they held: their rows are computed and not read.
  obs_lanes_.resize(static_cast<std::size_t>(update_->size() * rows * obs_), 0.0f);
  mu_lanes_.resize(static_cast<std::size_t>(update_->size() * rows * act_), 0.0f);
  const auto row = [&](std::size_t i) { return slot(who[i]) * rows + lane[i]; };
  for (std::size_t i = 0; i < who.size(); ++i) std::copy_n(s[i], obs_, obs_lanes_.data() + row(i) * obs_);
  update_->act_rows(obs_lanes_.data(), mu_lanes_.data(), rows);
  for (std::size_t i = 0; i < who.size(); ++i) std::copy_n(mu_lanes_.data() + row(i) * act_, act_, mu[i]);
}

void Agents::update(const std::vector<int>& who, const std::vector<Rng*>& sampling, const std::vector<bool>& actor,
                    WorkerPool& pool) {
  std::fill(updating_.begin(), updating_.end(), false);
  std::fill(actor_updating_.begin(), actor_updating_.end(), false);
  rows_.assign(replays_.size(), nullptr);
  draws_.assign(replays_.size(), nullptr);
  for (std::size_t i = 0; i < who.size(); ++i) {
    const auto k = static_cast<std::size_t>(who[i]);
    const std::int64_t s = slot(who[i]);
    updating_[static_cast<std::size_t>(s)] = true;
    actor_updating_[static_cast<std::size_t>(s)] = actor[i];
    rows_[k] = update_->minibatch(s);  // here: it may wait for the device to release the memory
    draws_[k] = sampling[i];
  }
  pool.for_each(who, [this](int k) {
    replay(k).sample_rows(batch_size_, *draws_[static_cast<std::size_t>(k)], rows_[static_cast<std::size_t>(k)]);
  });
  update_->update(updating_, actor_updating_);
}

std::shared_ptr<const AgentState> Agents::copy_of_agent(int k) {
  Config cpu = configs_[static_cast<std::size_t>(k)];
  cpu.device = "cpu";
  std::shared_ptr<AgentState> copy = blank_state(cpu, obs_, act_, torch::kCPU);
  copy->assign(update_->agent(slot(k)));
  return copy;
}

// Saved from a copy: the archive keeps the copy's tensors, which nothing else changes, so that the
// checkpoint can be written after training has moved on.
CheckpointPart Agents::agent_part(int k) {
  return {"agent", [this, k](torch::serialize::OutputArchive& a) { copy_of_agent(k)->save_state(a); },
          [this, k](torch::serialize::InputArchive& a) {
            loading_->load_state(a);
            update_->load_agent(slot(k), *loading_);
          }};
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

}  // namespace ddpg
