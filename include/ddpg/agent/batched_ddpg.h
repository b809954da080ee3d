#pragma once
// K independent DDPG agents trained as one (the many-seeds path): the same
// update as DDPG::update for every agent at once, each agent's networks a
// slice of [K, ...] tensors, batched matrix products (baddbmm) instead of one
// per agent, Adam with a step count per agent. On CUDA the update and acting
// are captured once as CUDA graphs (cuda_graph.h) and replayed.
//
// Agents never mix: every tensor op works per agent (a slice of the K), the
// summed loss differentiates into each agent's own gradient, and an agent
// that is not updating this step (in its warm-up, or finished) is left exactly
// as it was. Each agent is the experiment of its own seed: it starts from the
// weights a single run of that seed builds, and copy_agent() / load_agent()
// move it to and from an ordinary DDPG, whose checkpoints and files it uses.
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <torch/optim/adam.h>
#include <torch/types.h>

#include "ddpg/base/config.h"
#include "ddpg/agent/ddpg.h"
#include "ddpg/agent/networks.h"

namespace ddpg {

class CopyFence;
class GraphApi;
class GraphedCall;

// How a BatchedDDPG captures its update and acting (cuda_graph.h).
struct GraphOptions {
  // The graph API of each captured call; empty: CUDA's, where the device is CUDA and the config's
  // cuda_graphs is on. Tests pass a stand-in to exercise the fallback without a GPU.
  std::function<std::unique_ptr<GraphApi>()> api;
  // Where the one warning goes when a capture is given up; empty: a line on stderr.
  std::function<void(const std::string&)> warn;
};

// Adam (torch::optim::Adam's formula: L2 weight decay into the gradient) on K
// agents' parameters, all in one tensor p, element i belonging to agent
// agent_of[i]: only the agents whose update [K] (bool) is true take a step,
// each with its own step count in step [K] and its own learning rate in lr [K]
// (both float64 on the device, so that a CUDA graph can capture them; the
// options' lr is not used, their betas, eps and weight decay are).
void masked_adam(torch::Tensor& p, const torch::Tensor& grad, torch::Tensor& exp_avg, torch::Tensor& exp_avg_sq,
                 torch::Tensor& step, const torch::Tensor& update, const torch::Tensor& agent_of,
                 const torch::Tensor& lr, const torch::optim::AdamOptions& options);

class BatchedDDPG {
 public:
  // One agent per config; they differ at most in what the update does not see (seed, noise,
  // budgets) and in the per-agent values actor_lr, critic_lr and tau (a sweep trains as one
  // group): group_key() is what they share. Agent k starts from the weights of a single run of configs[k].
  // configs[0].cuda_graphs = false runs every update and action as it is.
  BatchedDDPG(const std::vector<Config>& configs, std::int64_t observation_size, std::int64_t action_size,
              torch::Device device, GraphOptions graphs = {});
  ~BatchedDDPG();
  BatchedDDPG(const BatchedDDPG&) = delete;
  BatchedDDPG& operator=(const BatchedDDPG&) = delete;

  std::int64_t size() const { return k_; }
  // Whether the update runs as a replayed CUDA graph by now, and which path runs and why.
  bool update_captured() const;
  std::string graph_status() const;
  torch::Device device() const { return device_; }

  // mu(s) of every agent for one observation each: observations [K, obs], actions [K, act], host memory.
  void act(const float* observations, float* actions);

  // Where agent k's minibatch goes before update(): N rows of s, a, r, s', terminal
  // (ReplayBuffer::sample_rows), in host memory the device copies from.
  float* minibatch_rows(std::int64_t k);
  // One update of the agents whose `updating` is true, on their minibatches; of those, the agents
  // whose `actor_updating` is false step only their critic (policy_frequency). Empty: all that update.
  void update(const std::vector<bool>& updating, const std::vector<bool>& actor_updating = {});
  // Agent k's means since its last take_update_stats().
  UpdateStats take_update_stats(std::int64_t k);

  // Agent k into an ordinary agent (networks, optimizers' state, running sums) and back.
  void copy_agent(std::int64_t k, DDPG& to) const;
  void load_agent(std::int64_t k, const DDPG& from);

  std::int64_t batch_row_size() const { return 2 * obs_ + act_ + 2; }

  // Why BatchedDDPG cannot train agents of this config ("" when it can): it computes dense layers,
  // not batch normalization. The trainer then trains each run with DDPG's reference update.
  static std::string unsupported(const Config& config);

  // An estimate of the bytes that `agents` agents of this config hold on their device while they
  // train: parameters, gradients, Adam's moments, the targets, the per-element agent indices, the
  // minibatches, and the update's intermediate tensors (which a CUDA graph keeps). It errs high.
  static std::int64_t device_bytes(const Config& config, std::int64_t observation_size, std::int64_t action_size,
                                   std::int64_t agents);

 private:
  struct Layer {
    std::int64_t in, out;
    Activation activation;
  };
  struct Net {
    std::vector<Layer> layers;
    int join = -1;
    torch::Tensor flat;               // every agent's parameters, layer by layer (make_net)
    std::vector<torch::Tensor> W, b;  // per layer: blocks of flat, [K, out, in] and [K, out]
    torch::Tensor agent_of;           // the agent of each element of flat
    torch::Tensor grad;               // like flat; W's and b's .grad are its blocks (trained networks)
    torch::Tensor exp_avg, exp_avg_sq, step;  // Adam's state, step [K] (trained networks)
    torch::Tensor lr;                         // [K] float64, each agent's learning rate (trained networks)
    torch::optim::AdamOptions options{1e-3};  // betas, eps and weight decay, shared
  };
  Net make_net(const LayerStack& stack, bool trained) const;
  torch::Tensor forward(const Net& net, const torch::Tensor& x, const torch::Tensor& second = {}) const;
  void update_on_device();  // the update itself, on batch_ and updating_
  void act_on_device();
  // Agent k's slice of a network, as one parameter tensor per module parameter (layers() order).
  static void copy_slice(const Net& net, std::int64_t k, torch::nn::Module& to);
  static void load_slice(Net& net, std::int64_t k, const torch::nn::Module& from);
  torch::Tensor agent_block(const Net& net, const torch::Tensor& flat, std::int64_t k, std::size_t param) const;

  std::int64_t k_, obs_, act_, batch_size_;
  torch::Device device_;
  double gamma_;
  torch::Tensor tau_;  // [K] float32, each agent's soft-update rate
  bool mask_terminals_;
  Net actor_, critic_, actor_target_, critic_target_;
  // The update's and acting's inputs and outputs: fixed device tensors (a CUDA graph reads and writes
  // fixed addresses) with pinned host copies.
  torch::Tensor batch_, updating_, actor_updating_, obs_in_, actions_out_;  // updating_ [K] bool
  torch::Tensor batch_host_, updating_host_, actor_updating_host_, obs_host_, actions_host_;
  torch::Tensor sum_critic_loss_, sum_actor_loss_, sum_q_;  // [K] running sums, on the device
  std::vector<std::int64_t> counts_, actor_counts_;          // updates per agent since its stats were taken
  std::unique_ptr<CopyFence> inputs_copied_, observations_copied_;  // guard the pinned host copies
  std::unique_ptr<GraphedCall> update_call_, act_call_;
};

}  // namespace ddpg
