#pragma once
// torch::optim::Adam's per-parameter state, for the two places that meet it: the reference update,
// whose Adam steps the agent's own moment tensors, and AgentState's save and load, which keep
// torch::optim::Adam's archive format. torch::optim keys that state by the parameter's TensorImpl (as
// a pointer in LibTorch 2.x, as that pointer printed to a string in 1.x); this is the one place that
// knows it.
#include <torch/optim/adam.h>

#include "ddpg/agent/agent_state.h"

namespace ddpg::adam_interop {

// The optimizer's state for `parameter`, made as its first step() would (step 0, zero moments) if absent.
torch::optim::AdamParamState& state_of(torch::optim::Adam& optimizer, const torch::Tensor& parameter);

// An Adam over `parameters` with `adam`'s options whose state is `adam` itself: the same moment
// tensors (so its step() writes them) and step count.
std::unique_ptr<torch::optim::Adam> bound_to(const std::vector<torch::Tensor>& parameters, const AdamState& adam);

}  // namespace ddpg::adam_interop
