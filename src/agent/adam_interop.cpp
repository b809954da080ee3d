#include "adam_interop.h"

#include <sstream>
#include <type_traits>

#include <torch/torch.h>

namespace ddpg::adam_interop {
namespace {

// How torch::optim keys its per-parameter state: by the parameter's TensorImpl, as a pointer
// (LibTorch 2.x) or as that pointer printed to a string (LibTorch 1.x, c10::guts::to_string).
template <typename State>
typename State::key_type state_key(const State&, const torch::Tensor& p) {
  using Key = typename State::key_type;
  if constexpr (std::is_same_v<Key, std::string>) {
    std::ostringstream os;
    os << p.unsafeGetTensorImpl();
    return os.str();
  } else {
    return static_cast<Key>(p.unsafeGetTensorImpl());
  }
}

}  // namespace

torch::optim::AdamParamState& state_of(torch::optim::Adam& optimizer, const torch::Tensor& p) {
  auto& states = optimizer.state();
  auto& slot = states[state_key(states, p)];
  if (!slot) {
    auto s = std::make_unique<torch::optim::AdamParamState>();
    s->step(0);
    s->exp_avg(torch::zeros_like(p, torch::MemoryFormat::Preserve));
    s->exp_avg_sq(torch::zeros_like(p, torch::MemoryFormat::Preserve));
    slot = std::move(s);
  }
  return static_cast<torch::optim::AdamParamState&>(*slot);
}

std::unique_ptr<torch::optim::Adam> bound_to(const std::vector<torch::Tensor>& parameters, const AdamState& adam) {
  auto optimizer = std::make_unique<torch::optim::Adam>(
      parameters, torch::optim::AdamOptions(adam.lr).weight_decay(adam.weight_decay));
  for (std::size_t i = 0; i < parameters.size(); ++i) {
    auto& s = state_of(*optimizer, parameters[i]);
    s.step(adam.step);
    s.exp_avg(adam.exp_avg[i]);  // the same tensors: torch::optim::Adam updates its moments in place
    s.exp_avg_sq(adam.exp_avg_sq[i]);
  }
  return optimizer;
}

}  // namespace ddpg::adam_interop
