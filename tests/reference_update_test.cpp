#include <gtest/gtest.h>

#include <sstream>
#include <torch/torch.h>

#include "ddpg/agent/agent_state.h"
#include "ddpg/agent/reference_update.h"
#include "ddpg/agent/update_math.h"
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

TEST(ReferenceUpdate, TargetsStartAsCopiesAndMoveByTau) {
  torch::manual_seed(1);
  Config c = small_config();
  c.tau = 0.25;
  AgentState agent(c, 3, 1, torch::kCPU);
  ReferenceUpdate update(agent);
  for (std::size_t i = 0; i < agent.actor()->parameters().size(); ++i)
    EXPECT_TRUE(torch::equal(agent.actor()->parameters()[i], agent.actor_target()->parameters()[i]));
  std::vector<torch::Tensor> target_before;
  for (const auto& p : agent.critic_target()->parameters()) target_before.push_back(p.clone());
  update.update(random_batch(32, 3, 1));
  const auto t = agent.critic_target()->parameters(), s = agent.critic()->parameters();
  for (std::size_t i = 0; i < t.size(); ++i)
    EXPECT_TRUE(torch::allclose(t[i], 0.25 * s[i] + 0.75 * target_before[i], 1e-6, 1e-7));
}

TEST(ReferenceUpdate, OneUpdateDecreasesCriticLossOnFixedBatch) {
  torch::manual_seed(2);
  Config c = small_config();
  AgentState agent(c, 3, 1, torch::kCPU);
  ReferenceUpdate update(agent);
  const Batch b = random_batch(32, 3, 1);
  auto loss = [&] {
    torch::NoGradGuard ng;
    const auto y = td_target(b.rewards, b.terminals,
                             agent.critic_target().ptr()->forward(b.next_states, agent.actor_target().ptr()->forward(b.next_states)),
                             c.gamma, c.mask_terminals);
    return torch::mse_loss(agent.critic().ptr()->forward(b.states, b.actions), y).item<double>();
  };
  const double before = loss();
  update.update(b);
  const UpdateStats stats = update.take_update_stats(0);
  EXPECT_EQ(stats.updates, 1);
  EXPECT_NEAR(stats.critic_loss, before, 1e-5 * std::max(1.0, before));  // the loss of the step just taken
  EXPECT_LT(loss(), before);
  EXPECT_EQ(update.take_update_stats(0).updates, 0);
  EXPECT_EQ(agent.critic_adam().step, 1);
  EXPECT_EQ(agent.actor_adam().step, 1);
}

// The update must be, step for step, the reference's learn(): critic Adam
// step on MSE, actor Adam step on -mean Q(s, mu(s)) with the UPDATED critic,
// soft update of the actor target, then of the critic target.
TEST(ReferenceUpdate, UpdateFollowsTheReferenceOrder) {
  const Config c = small_config();
  torch::manual_seed(3);
  AgentState agent(c, 3, 1, torch::kCPU);
  ReferenceUpdate update(agent);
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
    update.update(b);
  }
  const std::pair<torch::nn::Module*, torch::nn::Module*> pairs[] = {
      {agent.actor().ptr().get(), actor.get()}, {agent.critic().ptr().get(), critic.get()},
      {agent.actor_target().ptr().get(), actor_t.get()}, {agent.critic_target().ptr().get(), critic_t.get()}};
  for (const auto& [ours, ref] : pairs) {
    const auto a = ours->parameters(), b = ref->parameters();
    for (std::size_t i = 0; i < a.size(); ++i) EXPECT_TRUE(torch::allclose(a[i], b[i], 1e-6, 1e-7));
  }
}

TEST(AgentState, SaveAndLoadRestoresAllFourNetworksIntoTheSameMemory) {
  torch::manual_seed(4);
  const Config c = small_config();
  AgentState a(c, 3, 1, torch::kCPU);
  ReferenceUpdate(a).update(random_batch(32, 3, 1));
  const std::string path = ::testing::TempDir() + "/agent_roundtrip.pt";
  a.save(path);
  torch::manual_seed(5);
  AgentState b(c, 3, 1, torch::kCPU);
  ReferenceUpdate update(b);
  const float* memory = b.critic()->linear[1]->weight.data_ptr<float>();
  const auto version = b.version();
  b.load(path);
  EXPECT_EQ(b.critic()->linear[1]->weight.data_ptr<float>(), memory) << "a load must copy into the state's own memory";
  EXPECT_GT(b.version(), version);
  for (std::size_t i = 0; i < 4; ++i) EXPECT_TRUE(torch::equal(test::nets(a)[i], test::nets(b)[i])) << "network " << i;
  // The update bound before the load trains the loaded networks (and soft-updates their targets).
  const auto critic_before = b.critic()->linear[1]->weight.detach().clone();
  const auto target_before = b.actor_target()->linear[0]->weight.detach().clone();
  update.update(random_batch(32, 3, 1));
  EXPECT_FALSE(torch::equal(b.critic()->linear[1]->weight, critic_before));
  EXPECT_FALSE(torch::equal(b.actor_target()->linear[0]->weight, target_before));
}

// A state's checkpoint holds Adam too: a path bound before the load continues from the loaded steps and
// moments, as an agent that never stopped does.
TEST(AgentState, AStateLoadedIntoABoundPathTrainsOnAsOneThatNeverStopped) {
  const Config c = small_config();
  torch::manual_seed(6);
  AgentState a(c, 3, 1, torch::kCPU);
  ReferenceUpdate ua(a);
  for (int i = 0; i < 3; ++i) ua.update(random_batch(32, 3, 1));
  torch::serialize::OutputArchive out;
  a.save_state(out);
  std::ostringstream bytes;
  out.save_to(bytes);
  torch::manual_seed(7);
  AgentState b(c, 3, 1, torch::kCPU);
  ReferenceUpdate ub(b);
  ub.update(random_batch(32, 3, 1));  // b's own, then overwritten
  std::istringstream in_bytes(bytes.str());
  torch::serialize::InputArchive in;
  in.load_from(in_bytes);
  b.load_state(in);
  EXPECT_EQ(b.actor_adam().step, 3);
  const Batch next = random_batch(32, 3, 1);
  ua.update(next);
  ub.update(next);
  for (std::size_t i = 0; i < 4; ++i) EXPECT_TRUE(torch::equal(test::nets(a)[i], test::nets(b)[i])) << "network " << i;
  EXPECT_EQ(ua.take_update_stats(0).critic_loss, ub.take_update_stats(0).critic_loss);
}

// The reference path acts through forward() itself (the engine's acting: cpu_engine_test.cpp).
TEST(ReferenceUpdate, ActMatchesActorForward) {
  torch::manual_seed(6);
  Config c = small_config();
  AgentState agent(c, 3, 1, torch::kCPU);
  ReferenceUpdate update(agent);
  const float obs[3] = {0.1f, -0.5f, 2.0f};
  float a = 0;
  update.act(obs, &a);
  torch::NoGradGuard ng;
  EXPECT_EQ(a, agent.actor().ptr()->forward(torch::tensor({{0.1f, -0.5f, 2.0f}}))[0][0].item<float>());
}

}  // namespace
}  // namespace ddpg
