#include <gtest/gtest.h>
#include <torch/torch.h>

#include "ddpg/agent/ddpg.h"
#include "agents.h"

namespace ddpg {
namespace {

Config small_config() {
  Config c;
  c.actor_hidden = {16, 8};
  c.critic_hidden = {16, 8};
  c.batch_size = 32;
  return c;
}

Batch random_batch(int n, int obs, int act) {
  torch::manual_seed(99);
  return {torch::randn({n, obs}), torch::rand({n, act}) * 2 - 1, torch::randn({n, 1}),
          torch::randn({n, obs}), (torch::rand({n, 1}) < 0.3).to(torch::kFloat32)};
}

TEST(TdTarget, WithAndWithoutTerminalMask) {
  const auto r = torch::tensor({{1.0f}, {2.0f}}), d = torch::tensor({{0.0f}, {1.0f}}), q = torch::tensor({{10.0f}, {10.0f}});
  // The report: y = r + gamma Q' everywhere, terminal or not.
  EXPECT_TRUE(torch::allclose(td_target(r, d, q, 0.95, false), torch::tensor({{10.5f}, {11.5f}})));
  // Masked: y = r at a true terminal.
  EXPECT_TRUE(torch::allclose(td_target(r, d, q, 0.95, true), torch::tensor({{10.5f}, {2.0f}})));
}

TEST(DDPG, TargetsStartAsCopiesAndMoveByTau) {
  torch::manual_seed(1);
  Config c = small_config();
  c.tau = 0.25;
  DDPG agent(c, 3, 1, torch::kCPU);
  for (std::size_t i = 0; i < agent.actor->parameters().size(); ++i)
    EXPECT_TRUE(torch::equal(agent.actor->parameters()[i], agent.actor_target->parameters()[i]));
  std::vector<torch::Tensor> target_before;
  for (const auto& p : agent.critic_target->parameters()) target_before.push_back(p.clone());
  agent.update(random_batch(32, 3, 1));
  const auto t = agent.critic_target->parameters(), s = agent.critic->parameters();
  for (std::size_t i = 0; i < t.size(); ++i)
    EXPECT_TRUE(torch::allclose(t[i], 0.25 * s[i] + 0.75 * target_before[i], 1e-6, 1e-7));
}

TEST(DDPG, OneUpdateDecreasesCriticLossOnFixedBatch) {
  torch::manual_seed(2);
  Config c = small_config();
  DDPG agent(c, 3, 1, torch::kCPU);
  const Batch b = random_batch(32, 3, 1);
  auto loss = [&] {
    torch::NoGradGuard ng;
    const auto y = td_target(b.rewards, b.terminals,
                             agent.critic_target->forward(b.next_states, agent.actor_target->forward(b.next_states)),
                             c.gamma, c.mask_terminals);
    return torch::mse_loss(agent.critic->forward(b.states, b.actions), y).item<double>();
  };
  const double before = loss();
  agent.update(b);
  const UpdateStats stats = agent.take_update_stats();
  EXPECT_EQ(stats.updates, 1);
  EXPECT_NEAR(stats.critic_loss, before, 1e-5 * std::max(1.0, before));  // the loss of the step just taken
  EXPECT_LT(loss(), before);
  EXPECT_EQ(agent.take_update_stats().updates, 0);
}

// The update must be, step for step, the reference's learn(): critic Adam
// step on MSE, actor Adam step on -mean Q(s, mu(s)) with the UPDATED critic,
// soft update of the actor target, then of the critic target.
TEST(DDPG, UpdateFollowsTheReferenceOrder) {
  const Config c = small_config();
  torch::manual_seed(3);
  DDPG agent(c, 3, 1, torch::kCPU);
  torch::manual_seed(3);
  Actor actor = test::make_actor(3, 1, c.actor_hidden), actor_t = test::make_actor(3, 1, c.actor_hidden);
  Critic critic = test::make_critic(3, 1, c.critic_hidden), critic_t = test::make_critic(3, 1, c.critic_hidden);
  hard_update(*actor_t, *actor);
  hard_update(*critic_t, *critic);
  torch::optim::Adam actor_opt(actor->parameters(), torch::optim::AdamOptions(c.actor_lr));
  torch::optim::Adam critic_opt(critic->parameters(), torch::optim::AdamOptions(c.critic_lr));
  for (int step = 0; step < 3; ++step) {
    const Batch b = random_batch(32, 3, 1);
    torch::Tensor y;
    {
      torch::NoGradGuard ng;
      y = b.rewards + c.gamma * critic_t->forward(b.next_states, actor_t->forward(b.next_states));
    }
    auto lc = torch::mse_loss(critic->forward(b.states, b.actions), y);
    critic_opt.zero_grad();
    lc.backward();
    critic_opt.step();
    auto la = -critic->forward(b.states, actor->forward(b.states)).mean();
    actor_opt.zero_grad();
    la.backward();
    actor_opt.step();
    soft_update(*actor_t, *actor, c.tau);
    soft_update(*critic_t, *critic, c.tau);
    agent.update(b);
  }
  const std::pair<torch::nn::Module*, torch::nn::Module*> pairs[] = {
      {agent.actor.get(), actor.get()}, {agent.critic.get(), critic.get()},
      {agent.actor_target.get(), actor_t.get()}, {agent.critic_target.get(), critic_t.get()}};
  for (const auto& [ours, ref] : pairs) {
    const auto a = ours->parameters(), b = ref->parameters();
    for (std::size_t i = 0; i < a.size(); ++i) EXPECT_TRUE(torch::allclose(a[i], b[i], 1e-6, 1e-7));
  }
}

TEST(DDPG, SaveAndLoadRestoresAllFourNetworks) {
  torch::manual_seed(4);
  const Config c = small_config();
  DDPG a(c, 3, 1, torch::kCPU);
  a.update(random_batch(32, 3, 1));
  const std::string path = ::testing::TempDir() + "/agent_roundtrip.pt";
  a.save(path);
  torch::manual_seed(5);
  DDPG b(c, 3, 1, torch::kCPU);
  b.load(path);
  const std::pair<torch::nn::Module*, torch::nn::Module*> pairs[] = {
      {a.actor.get(), b.actor.get()}, {a.critic.get(), b.critic.get()},
      {a.actor_target.get(), b.actor_target.get()}, {a.critic_target.get(), b.critic_target.get()}};
  for (const auto& [x, y] : pairs) {
    const auto p = x->parameters(), q = y->parameters();
    ASSERT_EQ(p.size(), q.size());
    for (std::size_t i = 0; i < p.size(); ++i) EXPECT_TRUE(torch::equal(p[i], q[i]));
  }
  // Loading re-points the layers at the flat tensors the optimizers update:
  // an update after load must move the loaded networks (and soft-update their targets).
  const Batch batch = random_batch(32, 3, 1);
  const auto critic_before = b.critic->linear2->weight.detach().clone();
  const auto target_before = b.actor_target->linear1->weight.detach().clone();
  b.update(batch);
  EXPECT_FALSE(torch::equal(b.critic->linear2->weight, critic_before));
  EXPECT_FALSE(torch::equal(b.actor_target->linear1->weight, target_before));
}

// The reference path acts through forward() itself (the engine's acting: cpu_engine_test.cpp).
TEST(DDPG, ActMatchesActorForward) {
  torch::manual_seed(6);
  Config c = small_config();
  c.engine = "reference";
  DDPG agent(c, 3, 1, torch::kCPU);
  const float obs[3] = {0.1f, -0.5f, 2.0f};
  float a = 0;
  agent.act(obs, &a);
  torch::NoGradGuard ng;
  EXPECT_EQ(a, agent.actor->forward(torch::tensor({{0.1f, -0.5f, 2.0f}}))[0][0].item<float>());
}

}  // namespace
}  // namespace ddpg
