#pragma once
// The CPU engine: the fast path of one agent's update and acting on the CPU.
//
// The same update as the reference (reference_update.h: autograd,
// torch::optim::Adam, the report's order), computed as plain loops over the
// agent's own parameter and Adam memory (agent_state.h), with the matrix
// products in the BLAS that the build links (cblas_sgemm). What it leaves out
// is LibTorch's per-op dispatch and allocation, most of an update's time for
// networks this small (BENCHMARKS.md).
//
// It gives the same training as the reference up to float rounding, not the
// same bits: tests/cpu_engine_test.cpp holds each piece to a float32 rounding
// budget against its LibTorch op and checks whole agents against the
// reference. It runs any network a NetworkSpec describes (networks.h): any
// number of dense layers with ReLU, tanh or no activation, one second input
// joined by concatenation, and the paper's batch normalization in the modes the
// reference's modules are in (train: each minibatch's statistics; eval: the
// running ones).
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <torch/optim/adam.h>

#include "ddpg/agent/networks.h"
#include "ddpg/agent/update.h"

namespace ddpg {

// The BLAS and the vector code the engine was built with, for --version and bench.
std::string cpu_engine_build_description();

class CpuEngine final : public Update {
 public:
  // Why the engine cannot train networks of these specs on `device` ("" when it can): a build
  // without a BLAS, a device other than the CPU, a network it does not compute.
  static std::string declines(const NetworkSpec& actor, const NetworkSpec& critic, const torch::Device& device);

  // Trains `state` (which must outlive it; declines() must be "" for it): its networks' and Adam's own
  // memory, which never moves (agent_state.h).
  explicit CpuEngine(AgentState& state);
  ~CpuEngine() override;
  CpuEngine(const CpuEngine&) = delete;
  CpuEngine& operator=(const CpuEngine&) = delete;

  // The reference's update and acting (reference_update.h), computed here.
  void update(const Batch& batch, bool update_actor = true);
  void act_one(const float* observation, float* action);

  std::int64_t size() const override { return 1; }
  void act(const float* observations, float* actions) override { act_one(observations, actions); }
  void act_rows(const float* observations, float* actions, std::int64_t rows) override {
    for (std::int64_t r = 0; r < rows; ++r)
      act_one(observations + r * state_.observation_size(), actions + r * state_.action_size());
  }
  float* minibatch(std::int64_t) override { return rows_.rows(); }
  void update(const std::vector<bool>& updating, const std::vector<bool>& actor) override;
  UpdateStats take_update_stats(std::int64_t k) override;
  const AgentState& agent(std::int64_t) override { return state_; }
  void load_agent(std::int64_t, const AgentState& from) override { state_.assign(from); }
  std::string describe() const override { return "the CPU engine (" + cpu_engine_build_description() + ")"; }

 private:
  struct Impl;
  AgentState& state_;
  std::unique_ptr<Impl> impl_;
  MinibatchRows rows_;
};

// The engine's pieces, on raw row-major float32 arrays. A dense layer is
// y = act(x W^T + b) with x [n, in], W [out, in] (torch::nn::Linear's layout).
namespace cpu {

using Index = std::int64_t;

// One network's forward and backward pass over its parameters' memory.
class Mlp {
 public:
  // The network its spec describes, over the module's parameter and buffer memory (which never moves);
  // trained: keeps gradient buffers (for the networks that Adam updates). Batch norm runs in the mode
  // the module is in, as its forward() would: train mode normalizes with each minibatch's statistics
  // and moves the running ones (the module's buffers), eval mode uses the running ones.
  Mlp(const NetworkImpl& network, bool trained);

  // What a forward pass keeps for the backward pass; reused from call to call.
  struct Tape {
    std::vector<const float*> input;         // each layer's input (to its Linear)
    std::vector<std::vector<float>> output;  // each layer's activation output
    std::vector<float> joined;               // concat(previous, second input) where it joins
    // Batch norm, per layer that has it: its output, x-hat = (x - mean) / sqrt(var + eps), 1 / sqrt(var + eps).
    std::vector<std::vector<float>> normed, xhat, inv_std;
    std::vector<double> mean, var;
    const float* out() const { return output.back().data(); }
  };
  struct Scratch {
    std::vector<std::vector<float>> dz, dx, dn;
    std::vector<double> sums, sums2;
  };

  // In train mode it moves batch norm's running statistics, as the module's forward() does.
  void forward(const float* x, const float* second, Index rows, Tape& tape);
  // From dL/d(output) [rows, out]: with weight_grads, every layer's dW and db (and its batch norm's
  // dgamma and dbeta, through the minibatch statistics of the last forward());
  // with d_second, dL/d(second input) [rows, second size]. Stops where nothing more is needed.
  void backward(const Tape& tape, const float* d_out, Index rows, bool weight_grads, float* d_second,
                Scratch& scratch);
  // The network on one input row (acting), through transposed weights kept from one call to the
  // next; after the weights changed, weights_changed() first.
  void forward_one(const float* x, float* y);
  void weights_changed() { one_stale_ = true; }

  // A BatchNorm1d on a layer's state-path input, over the module's memory.
  struct Norm {
    Index size = 0;  // 0: the layer has none
    float *gamma = nullptr, *beta = nullptr, *running_mean = nullptr, *running_var = nullptr;
    std::int64_t* batches_tracked = nullptr;
    double eps = 1e-5, momentum = 0.1;  // the module's, in double as LibTorch's kernel has them
    std::vector<float> dgamma, dbeta;  // gradients, when trained
  };
  struct Layer {
    Activation activation;
    Index in = 0, out = 0;
    float *W = nullptr, *b = nullptr;
    std::vector<float> dW, db;  // gradients, when trained
    Norm norm;
  };
  std::vector<Layer> layers;
  int join = -1;  // the layer whose input is concat(previous, second input)
  Index second_size = 0;
  bool batch_statistics = false;  // batch norm in train mode (the module's mode when built)

 private:
  // forward_one's transposed weights and its hidden rows.
  std::vector<std::vector<float>> one_wt_;
  bool one_stale_ = true;
  std::vector<float> one_h_[2], one_n_;
};

// One step of torch::optim::Adam (no AMSGrad) on one parameter tensor of n
// values with gradient g and moments m, v; `step` counts this step (1 first).
void adam(float* p, const float* g, float* m, float* v, Index n, const torch::optim::AdamOptions& options,
          std::int64_t step);
// target <- (1 - tau) target + tau source.
void soft_update(float* target, const float* source, Index n, float tau);

}  // namespace cpu
}  // namespace ddpg
