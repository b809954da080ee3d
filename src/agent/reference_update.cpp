#include "ddpg/agent/reference_update.h"

#include <torch/torch.h>

#include "adam_interop.h"
#include "ddpg/agent/update_math.h"

namespace ddpg {

ReferenceUpdate::ReferenceUpdate(AgentState& state)
    : state_(state),
      actor_(state.actor_),
      actor_target_(state.actor_target_),
      critic_(state.critic_),
      critic_target_(state.critic_target_),
      actor_optimizer_(adam_interop::bound_to(actor_->parameters(), state.actor_adam_)),
      critic_optimizer_(adam_interop::bound_to(critic_->parameters(), state.critic_adam_)),
      seen_version_(state.version()),
      rows_(state.config().batch_size, state.observation_size(), state.action_size(), state.device()) {
  act_host_ = torch::zeros({1, state.observation_size()});
  act_input_ = state.device().is_cpu() ? act_host_ : torch::zeros({1, state.observation_size()}, state.device());
}

void ReferenceUpdate::follow_loads() {
  if (state_.version() == seen_version_) return;
  // The moments are the state's own tensors, loaded in place; the step counts are torch::optim's copies.
  for (const auto& p : actor_->parameters()) adam_interop::state_of(*actor_optimizer_, p).step(state_.actor_adam_.step);
  for (const auto& p : critic_->parameters())
    adam_interop::state_of(*critic_optimizer_, p).step(state_.critic_adam_.step);
  seen_version_ = state_.version();
}

// The report's update() (DDPG-RL-final model.py), in its order.
void ReferenceUpdate::update(const Batch& b, bool update_actor) {
  follow_loads();
  const Config& c = state_.config();
  // Set y_i = r_i + gamma Q'(s_{i+1}, mu'(s_{i+1}))
  torch::Tensor y;
  {
    torch::NoGradGuard no_grad;
    const auto next_q = critic_target_->forward(b.next_states, actor_target_->forward(b.next_states));
    y = td_target(b.rewards, b.terminals, next_q, c.gamma, c.mask_terminals);
  }

  // Update the critic by minimizing L = 1/N sum (y_i - Q(s_i, a_i))^2
  const auto q = critic_->forward(b.states, b.actions);
  const auto critic_loss = torch::mse_loss(q, y);
  critic_optimizer_->zero_grad();
  critic_loss.backward();
  critic_optimizer_->step();
  ++state_.critic_adam_.step;
  if (!update_actor) {  // policy_frequency: the actor and the targets wait for their step
    record(critic_loss, nullptr, q);
    return;
  }

  // Update the actor with the sampled policy gradient: minimize -mean Q(s, mu(s))
  // against the just-updated critic
  const auto actor_loss = -critic_->forward(b.states, actor_->forward(b.states)).mean();
  actor_optimizer_->zero_grad();
  actor_loss.backward();
  actor_optimizer_->step();
  ++state_.actor_adam_.step;

  // Update the target networks
  soft_update(*actor_target_, *actor_, c.tau);
  soft_update(*critic_target_, *critic_, c.tau);

  record(critic_loss, &actor_loss, q);
}

void ReferenceUpdate::record(const torch::Tensor& critic_loss, const torch::Tensor* actor_loss, const torch::Tensor& q) {
  torch::NoGradGuard no_grad;
  UpdateSums& sums = state_.sums_;
  sums.critic_loss.add_(critic_loss);
  sums.q.add_(q.mean());
  ++sums.count;
  if (!actor_loss) return;
  sums.actor_loss.add_(*actor_loss);
  ++sums.actor_count;
}

void ReferenceUpdate::update(const std::vector<bool>& updating, const std::vector<bool>& actor) {
  if (updating.at(0)) update(rows_.batch(), actor.empty() || actor[0]);
}

UpdateStats ReferenceUpdate::take_update_stats(std::int64_t) { return take_stats(state_.sums_); }

void ReferenceUpdate::act_one(const float* observation, float* action) {
  torch::NoGradGuard no_grad;
  std::copy_n(observation, state_.observation_size(), act_host_.data_ptr<float>());
  act_input_.copy_(act_host_);
  const bool bn = actor_->spec.batch_norm;
  if (bn) actor_->eval();  // acting normalizes with the running statistics
  const auto mu = actor_->forward(act_input_).to(torch::kCPU);
  if (bn) actor_->train();
  std::copy_n(mu.data_ptr<float>(), state_.action_size(), action);
}

}  // namespace ddpg
