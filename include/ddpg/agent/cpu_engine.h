#pragma once
// The fast path of DDPG::update and DDPG::act on the CPU.
//
// The same update as the reference in ddpg.cpp (autograd, torch::optim::Adam,
// the report's order), computed as plain loops over the networks' own
// parameter memory and torch::optim::Adam's own state, with the matrix
// products in the BLAS that the build links (cblas_sgemm). What it leaves out
// is LibTorch's per-op dispatch and allocation, most of an update's time for
// networks this small (BENCHMARKS.md).
//
// It gives the same training as the reference up to float rounding, not the
// same bits: tests/cpu_engine_test.cpp holds each piece to a float32 rounding
// budget against its LibTorch op and checks whole agents against the
// reference. It runs any network that layers() describes (networks.h): dense
// layers with ReLU, tanh or no activation, and one second input joined by
// concatenation.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <torch/optim/adam.h>

#include "ddpg/agent/networks.h"

namespace ddpg {

class DDPG;
struct Batch;
struct UpdateSums;

// Why the engine cannot run `agent` ("" when it can): a build without a BLAS,
// a device other than the CPU, a network or optimizer it does not compute.
std::string cpu_engine_unsupported(const DDPG& agent);
// The BLAS and the vector code the engine was built with, for --version and bench.
std::string cpu_engine_build_description();

class CpuEngine {
 public:
  // Binds to the agent's networks, optimizers and running sums; cpu_engine_unsupported() must be "".
  CpuEngine(DDPG& agent, UpdateSums& sums);
  ~CpuEngine();
  CpuEngine(const CpuEngine&) = delete;
  CpuEngine& operator=(const CpuEngine&) = delete;

  void update(const Batch& batch, bool update_actor = true);
  void act(const float* observation, float* action);
  // After something gave the parameters or the optimizer state new memory (a checkpoint load).
  void rebind();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The engine's pieces, on raw row-major float32 arrays. A dense layer is
// y = act(x W^T + b) with x [n, in], W [out, in] (torch::nn::Linear's layout).
namespace cpu {

using Index = std::int64_t;

// One network's forward and backward pass over its parameters' memory.
class Mlp {
 public:
  // trained: keeps gradient buffers (for the networks that Adam updates).
  Mlp(const LayerStack& stack, Index second_input_size, bool trained);

  // What a forward pass keeps for the backward pass; reused from call to call.
  struct Tape {
    std::vector<const float*> input;         // each layer's input
    std::vector<std::vector<float>> output;  // each layer's activation output
    std::vector<float> joined;               // concat(previous, second input) where it joins
    const float* out() const { return output.back().data(); }
  };
  struct Scratch {
    std::vector<std::vector<float>> dz, dx;
    std::vector<double> sums;
  };

  // Reads the parameters' current memory; again after anything replaces it.
  void bind();
  void forward(const float* x, const float* second, Index rows, Tape& tape) const;
  // From dL/d(output) [rows, out]: with weight_grads, every layer's dW and db;
  // with d_second, dL/d(second input) [rows, second size]. Stops where nothing more is needed.
  void backward(const Tape& tape, const float* d_out, Index rows, bool weight_grads, float* d_second,
                Scratch& scratch);
  // The network on one input row (acting).
  void forward_one(const float* x, float* y);
  // After the engine wrote the weights itself (the tensors' version counters do not see that).
  void parameters_changed() { one_stale_ = true; }

  struct Layer {
    torch::nn::Linear linear{nullptr};
    Activation activation;
    Index in = 0, out = 0;
    float *W = nullptr, *b = nullptr;
    std::vector<float> dW, db;  // gradients, when trained
  };
  std::vector<Layer> layers;
  int join = -1;  // the layer whose input is concat(previous, second input)
  Index second_size = 0;

 private:
  // forward_one's transposed weights, the weight versions they were made from, its hidden rows.
  std::vector<std::vector<float>> one_wt_;
  std::vector<std::int64_t> one_versions_, one_versions_now_;
  bool one_stale_ = true;
  std::vector<float> one_h_[2];
};

// One step of torch::optim::Adam (no AMSGrad) on one parameter tensor of n
// values with gradient g and moments m, v; `step` counts this step (1 first).
void adam(float* p, const float* g, float* m, float* v, Index n, const torch::optim::AdamOptions& options,
          std::int64_t step);
// target <- (1 - tau) target + tau source.
void soft_update(float* target, const float* source, Index n, float tau);

}  // namespace cpu
}  // namespace ddpg
