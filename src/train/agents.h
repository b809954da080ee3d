#pragma once
// The agents of the runs one training process trains (one run, or a batched group) with their
// replay memories: what the loop (trainer.cpp) asks of them. One Update (update.h) trains them all,
// on the path choose_update() picks.
#include <cstdint>
#include <memory>
#include <vector>

#include <torch/types.h>

#include "ddpg/agent/update.h"
#include "ddpg/train/checkpoint.h"
#include "ddpg/train/replay_buffer.h"
#include "ddpg/train/trainer.h"
#include "worker_pool.h"

namespace ddpg {

class Agents {
 public:
  // `group`: BatchedDDPG where it computes the networks, else each run on its own (the observer hears why).
  Agents(const std::vector<Config>& configs, std::int64_t obs, std::int64_t act, torch::Device device, bool group,
         const TrainObserver& observer);
  // mu(s_k) into mu[k] for the runs k in `who`.
  void act(const std::vector<int>& who, const std::vector<const float*>& s, const std::vector<float*>& mu);
  // The same with up to `lanes` observations a run (a batched test's episodes side by side): row i is
  // run who[i]'s observation s[i] in its lane lane[i] < lanes, and mu[i] gets its action.
  void act(const std::vector<int>& who, const std::vector<int>& lane, int lanes, const std::vector<const float*>& s,
           const std::vector<float*>& mu);
  ReplayBuffer& replay(int k) { return *replays_[static_cast<std::size_t>(k)]; }
  // One update of each agent k in `who`, on a minibatch its sampling generator draws from its replay
  // memory (the draws side by side on the pool's workers); its actor and targets too where `actor`
  // says so (policy_frequency).
  void update(const std::vector<int>& who, const std::vector<Rng*>& sampling, const std::vector<bool>& actor,
              WorkerPool& pool);
  UpdateStats take_update_stats(int k) { return update_->take_update_stats(slot(k)); }
  // Run k's agent as it is now: its test policy and its final files.
  const AgentState& agent(int k) { return update_->agent(slot(k)); }
  // Run k's agent as it is now, copied out into a CPU state of its own (a snapshot to write later).
  std::shared_ptr<const AgentState> copy_of_agent(int k);
  // Run k's agent (networks, Adam's state, sums) as a checkpoint part; saving writes a copy.
  CheckpointPart agent_part(int k);

  // regroup_tail: whether these agents are a batched group that may go on smaller, and its size now.
  bool regroups() const { return regroups_ && update_->size() > 1; }
  std::int64_t group_size() const { return update_->size(); }
  // Only the runs in `keep` go on, as a batched group of their number: each agent's whole state
  // (networks, targets, Adam, sums) copied over exactly; the replay memories stay as they are.
  void regroup(const std::vector<int>& keep);

 private:
  // Run k's agent's place in the update (k itself until a regroup).
  std::int64_t slot(int k) const;
  void size_rows();

  std::unique_ptr<Update> update_;
  std::vector<Config> configs_;
  torch::Device device_;
  GraphOptions graphs_;
  bool regroups_;
  std::vector<std::int64_t> slots_;  // by run: its agent's index in update_, -1 once regrouped out
  std::int64_t obs_, act_;
  int batch_size_;
  std::vector<std::unique_ptr<ReplayBuffer>> replays_;
  std::unique_ptr<AgentState> loading_;  // a checkpoint's agent, on its way in
  std::vector<float> obs_rows_, mu_rows_, obs_lanes_, mu_lanes_;
  std::vector<bool> updating_, actor_updating_;
  std::vector<float*> rows_;   // each updating run's minibatch memory
  std::vector<Rng*> draws_;    // and its sampling generator, by run
};

// The agents of `configs` on `device`, with the env's shapes.
std::unique_ptr<Agents> make_agents(const std::vector<Config>& configs, const torch::Device& device, bool group,
                                    const TrainObserver& observer);

}  // namespace ddpg
