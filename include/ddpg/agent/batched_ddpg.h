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
// state it is built from (a single run's start, initial_state()), and agent()
// / load_agent() move it out to and in from an AgentState, whose checkpoints
// and files it uses.
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <torch/optim/adam.h>
#include <torch/types.h>

#include "ddpg/agent/agent_state.h"
#include "ddpg/agent/networks.h"
#include "ddpg/agent/update.h"
#include "ddpg/base/config.h"

namespace ddpg {

class CopyFence;
class GraphApi;
class GraphedCall;

// Adam (torch::optim::Adam's formula: L2 weight decay into the gradient) on K
// agents' parameters, all in one tensor p, element i belonging to agent
// agent_of[i]: only the agents whose update [K] (bool) is true take a step,
// each with its own step count in step [K] and its own learning rate in lr [K]
// (both float64 on the device, so that a CUDA graph can capture them; the
// options' lr is not used, their betas, eps and weight decay are).
// `fused` (on CUDA, where this build has them): as one kernel over p (src/agent/cuda_kernels.h) that
// rounds as these ATen ops do.
void masked_adam(torch::Tensor& p, const torch::Tensor& grad, torch::Tensor& exp_avg, torch::Tensor& exp_avg_sq,
                 torch::Tensor& step, const torch::Tensor& update, const torch::Tensor& agent_of,
                 const torch::Tensor& lr, const torch::optim::AdamOptions& options, bool fused = false);
// Whether this build has the fused CUDA kernels (a CUDA build with a CUDA compiler).
bool fused_kernels_built();

// Batch norm of K agents at once, each agent's features over its own rows: x [K, N, F], scale gamma and
// shift beta [K, F], running mean and variance [K, F] (moved in place). `track` [K] bool defined: train
// mode, normalizing with each agent's minibatch mean and biased variance and moving the running
// statistics (BatchNorm1d's momentum, the unbiased variance) of the agents it marks, the others' left
// exactly as they were; undefined: eval mode, with the running statistics. `one_call` (fused_batch_norm,
// on CUDA): the K agents' features as the K x F columns of one torch::batch_norm, a few kernels instead
// of the written-out form's twenty or so; it rounds as LibTorch's batch norm does, which the written-out
// form (the CPU's, whose bytes the group tests hold) does not.
torch::Tensor batch_norm_each(const torch::Tensor& x, const torch::Tensor& gamma, const torch::Tensor& beta,
                              const torch::Tensor& running_mean, const torch::Tensor& running_var,
                              const torch::Tensor& track, double momentum, double eps, bool one_call);

class BatchedDDPG final : public Update {
 public:
  // The config keys whose values the agents of one group share: the networks, the update's
  // hyperparameters but the per-agent ones (actor_lr, critic_lr, tau: [K] tensors here) and the device.
  // Their envs may differ where the shapes agree (group.h's group_key adds the observation and action
  // sizes): each run steps its own env. Noise, budgets and seeds are each run's own anyway.
  static const std::vector<std::string>& shared_keys();
  // Why BatchedDDPG cannot train agents of these specs ("" when it can). It computes every network a
  // NetworkSpec describes, batch norm included; the seam stays for the next kind of layer.
  static std::string declines(const NetworkSpec& actor, const NetworkSpec& critic);

  // One agent per start state, each trained from it: they share shared_keys() (their configs'
  // values) and may differ in actor_lr, critic_lr and tau. On `device`; the first config's
  // cuda_graphs = false runs every update and action as it is.
  BatchedDDPG(const std::vector<const AgentState*>& starts, torch::Device device, GraphOptions graphs = {});
  ~BatchedDDPG() override;
  BatchedDDPG(const BatchedDDPG&) = delete;
  BatchedDDPG& operator=(const BatchedDDPG&) = delete;

  // Whether the update runs as a replayed CUDA graph by now, and which path runs and why.
  bool update_captured() const;
  std::string graph_status() const;
  torch::Device device() const { return device_; }

  std::int64_t size() const override { return k_; }
  // mu(s) of every agent for one observation each: observations [K, obs], actions [K, act], host memory.
  void act(const float* observations, float* actions) override { act_rows(observations, actions, 1); }
  // The same for `rows` observations each ([K, rows, obs], [K, rows, act]): one forward pass (on CUDA a
  // graph replay) for them all; each row count its own buffers and graph, made at its first call.
  void act_rows(const float* observations, float* actions, std::int64_t rows) override;
  // Agent k's minibatch rows (ReplayBuffer::sample_rows), in host memory the device copies from.
  float* minibatch(std::int64_t k) override;
  void update(const std::vector<bool>& updating, const std::vector<bool>& actor_updating = {}) override;
  UpdateStats take_update_stats(std::int64_t k) override;
  // Agent k copied out into a CPU state (valid until the next call), and agent k given `from`.
  const AgentState& agent(std::int64_t k) override;
  void load_agent(std::int64_t k, const AgentState& from) override;
  // Agent k into `to` (networks, Adam's state, running sums); `to` has this group's shapes.
  void copy_agent(std::int64_t k, AgentState& to) const;
  std::string describe() const override { return "BatchedDDPG, " + graph_status(); }

  std::int64_t batch_row_size() const { return minibatch_row_size(obs_, act_); }

  // An estimate of the bytes that `agents` agents of this config hold on their device while they
  // train: parameters, gradients, Adam's moments, the targets, the per-element agent indices, the
  // minibatches, and the update's intermediate tensors (which a CUDA graph keeps). It errs high.
  static std::int64_t device_bytes(const Config& config, std::int64_t observation_size, std::int64_t action_size,
                                   std::int64_t agents);

  // The floor of one agent's update work per env step: the matrix products' floating-point operations
  // (2 per multiply-add) of the update as update_on_device() computes it, with the actor's half every
  // policy_frequency steps: the target networks' forward passes; the critic's forward pass and its
  // backward pass (weights, and inputs past its first layer); the actor's forward pass, the critic's
  // forward and input backward passes on its actions, and the actor's backward pass. Elementwise work
  // (activations, batch norm, Adam) is left out: a few percent at these widths.
  static double flops_per_env_step(const Config& config, std::int64_t observation_size, std::int64_t action_size);

 private:
  struct Layer {
    std::int64_t in, out;
    Activation activation;
    std::int64_t norm = 0;  // the width of the batch norm on its state-path input; 0: none
  };
  // A module parameter (in its parameters() order) as a block of flat: [K, per_agent] at offset.
  struct Block {
    std::int64_t offset, per_agent;
    std::vector<std::int64_t> shape;  // one agent's
  };
  struct Net {
    std::vector<Layer> layers;
    int join = -1;
    torch::Tensor flat;               // every agent's parameters, parameter by parameter (make_net)
    std::vector<Block> blocks;        // flat's blocks, in the module's parameters() order
    std::vector<torch::Tensor> W, b;  // per layer: blocks of flat, [K, out, in] and [K, out]
    std::vector<torch::Tensor> gamma, beta;  // per layer with batch norm: blocks of flat, [K, norm]
    torch::Tensor agent_of;           // the agent of each element of flat
    torch::Tensor grad;               // like flat; W's and b's .grad are its blocks (trained networks)
    torch::Tensor exp_avg, exp_avg_sq, step;  // Adam's state, step [K] (trained networks)
    torch::Tensor lr;                         // [K] float64, each agent's learning rate (trained networks)
    torch::optim::AdamOptions options{1e-3};  // betas, eps and weight decay, shared
    // Batch norm: whether the module is in train mode (each minibatch's statistics; the targets
    // with target_batch_norm = "batch"), its eps and momentum, and per layer the running mean and
    // variance [K, norm] as blocks of `running` (what the targets follow), and the batches each
    // agent's network has normalized (num_batches_tracked), [K] int64.
    bool batch_statistics = false;
    double eps = 1e-5, momentum = 0.1;
    torch::Tensor running, running_agent_of, batches_tracked;
    std::vector<torch::Tensor> running_mean, running_var;
  };
  Net make_net(const NetworkImpl& module, bool trained) const;
  // The network on x [K, N, in] (and the second input where it joins). `track` [K] bool defined: batch
  // norm in train mode, normalizing with each agent's minibatch statistics and moving the running ones
  // of the agents it marks; undefined: with the running statistics (eval mode).
  torch::Tensor forward(const Net& net, const torch::Tensor& x, const torch::Tensor& second = {},
                        const torch::Tensor& track = {}) const;
  // One layer's b + x W^T, every agent its own (b [K, out], x [K, N, in], W [K, out, in]).
  torch::Tensor affine(const torch::Tensor& b, const torch::Tensor& x, const torch::Tensor& W) const;
  // The mode a target network normalizes in (its module's): `updating` in train mode, else undefined.
  static torch::Tensor target_track(const Net& net, const torch::Tensor& updating);
  void make_calls(GraphOptions graphs, bool cuda_graphs);
  void update_on_device(bool with_actor);  // the update itself, on batch_ and updating_
  void soft_update_flat(Net& target, const Net& source, const torch::Tensor& rate) const;
  // Acting on `rows` observations per agent: fixed device tensors (a CUDA graph reads and writes fixed
  // addresses) with pinned host copies, and the graph.
  struct Acting {
    torch::Tensor obs_in, obs_host, actions_out, actions_host;  // [K, rows, obs], [K, rows, act]
    std::unique_ptr<CopyFence> observations_copied;            // guards obs_host
    std::unique_ptr<GraphedCall> call;
  };
  Acting& acting(std::int64_t rows);
  // Agent k's slice of a network, as the module's parameters and batch norm buffers.
  void copy_slice(const Net& net, std::int64_t k, const NetworkImpl& to) const;
  void load_slice(Net& net, std::int64_t k, const NetworkImpl& from);
  // Agent k's part of a tensor laid out as flat (flat, Adam's moments), for module parameter `param`.
  torch::Tensor agent_block(const Net& net, const torch::Tensor& flat, std::int64_t k, std::size_t param) const;

  std::int64_t k_, obs_, act_, batch_size_;
  torch::Device device_;
  double gamma_;
  torch::Tensor tau_;  // [K] float32, each agent's soft-update rate
  bool mask_terminals_;
  bool fused_;  // fused_optimizer on CUDA, with the kernels built
  bool one_call_batch_norm_;  // fused_batch_norm on CUDA
  Net actor_, critic_, actor_target_, critic_target_;
  // The update's inputs: fixed device tensors (a CUDA graph reads fixed addresses) with pinned host copies.
  torch::Tensor batch_, updating_, actor_updating_;  // updating_ [K] bool
  torch::Tensor batch_host_, updating_host_, actor_updating_host_;
  torch::Tensor sum_critic_loss_, sum_actor_loss_, sum_q_;  // [K] running sums, on the device
  std::vector<std::int64_t> counts_, actor_counts_;          // updates per agent since its stats were taken
  std::unique_ptr<CopyFence> inputs_copied_;  // guards batch_host_
  std::unique_ptr<GraphedCall> update_call_, critic_call_;
  GraphOptions graphs_;                                   // for each Acting's call
  std::map<std::int64_t, std::unique_ptr<Acting>> acting_;  // by rows per agent
  std::int64_t critic_calls_ = 0;  // how often the critic-only update ran
  std::vector<double> actor_lr_, critic_lr_;  // per agent, for the states copied out
  std::unique_ptr<AgentState> scratch_;       // agent(k)'s copy
};

}  // namespace ddpg
