// BatchedDDPG (K agents as one) against DDPG's reference update, on the CPU.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <optional>
#include <stdexcept>

#include "ddpg/agent/batched_ddpg.h"
#include "ddpg/agent/cuda_graph.h"
#include "ddpg/agent/reference_update.h"
#include "ddpg/base/seeding.h"
#include "agents.h"

namespace ddpg {
namespace {

constexpr double kU = 0x1.0p-24;  // float32 unit roundoff

// One random minibatch per agent and update: rows s, a, r, s', terminal.
std::vector<Batch> batches(int count, int n, int obs, int act, std::uint64_t seed) {
  torch::manual_seed(seed);
  std::vector<Batch> out;
  for (int i = 0; i < count; ++i)
    out.push_back({torch::randn({n, obs}), torch::rand({n, act}) * 2 - 1, -torch::rand({n, 1}) * 10,
                   torch::randn({n, obs}), (torch::rand({n, 1}) < 0.1).to(torch::kFloat32)});
  return out;
}

using test::put_rows;

TEST(MaskedAdam, IsTorchOptimAdamPerAgentAndLeavesTheOthersAlone) {
  // Three agents of 50 parameters: agent 1 steps twice, agent 0 once, agent 2 never.
  const torch::optim::AdamOptions o = torch::optim::AdamOptions(1e-2).weight_decay(0.01);
  torch::manual_seed(1);
  const auto start = torch::randn({3, 50});
  auto p = start.clone().reshape(-1), m = torch::zeros({150}), v = torch::zeros({150});
  auto step = torch::zeros({3}, torch::kFloat64);
  const auto agent_of = torch::arange(3, torch::kInt64).repeat_interleave(50);
  const std::vector<std::vector<bool>> rounds = {{true, true, false}, {false, true, false}};
  std::vector<torch::Tensor> grads;
  for (const auto& r : rounds) {
    const auto g = torch::randn({150});
    grads.push_back(g);
    masked_adam(p, g, m, v, step, torch::tensor(std::vector<int>{r[0], r[1], r[2]}).to(torch::kBool), agent_of,
                torch::tensor({1e-2, 1e-2, 1e-2}, torch::kFloat64), o);
  }
  EXPECT_TRUE(torch::equal(step, torch::tensor({1.0, 2.0, 0.0}, torch::kFloat64)));
  for (int k = 0; k < 3; ++k) {
    auto q = start[k].clone().requires_grad_(true);
    torch::optim::Adam adam({q}, o);
    for (std::size_t i = 0; i < rounds.size(); ++i) {
      if (!rounds[i][static_cast<std::size_t>(k)]) continue;
      q.mutable_grad() = grads[i].view({3, 50})[k].clone();
      adam.step();
    }
    const auto ours = p.view({3, 50})[k];
    if (k == 2) EXPECT_TRUE(torch::equal(ours, start[2])) << "an agent that never updated moved";
    else EXPECT_TRUE(torch::allclose(ours, q.detach(), 1e-6, 1e-7)) << "agent " << k;
  }
}

// K = 1 trains like DDPG's reference update on the same minibatches, within the
// whole-agent budget of tests/cpu_engine_test.cpp (0.25% of how far training
// moved each network over 10 updates, plus the in-place updates' rounding).
TEST(BatchedDDPG, OneAgentTrainsLikeTheReference) {
  // 0 the report preset, 1 the paper's without batch norm, 2 three hidden layers, 3 the paper's with
  // batch norm, 4 with the targets' batch norm in train mode, 5 batch norm with the action at layer 1.
  for (const int setup : {0, 1, 2, 3, 4, 5}) {
    const bool paper = setup == 1 || setup >= 3;
    const char* const names[] = {"report preset", "paper preset, no batch norm", "three hidden layers",
                                 "paper preset", "paper preset, target_batch_norm = batch", "batch norm, action at layer 1"};
    SCOPED_TRACE(names[setup]);
    Config c = paper ? paper_preset() : Config{};
    if (setup == 2) {
      c.actor_hidden = {64, 32, 16};
      c.critic_hidden = {48, 24, 12};
      c.critic_action_layer = 3;
    }
    c.batch_norm = setup >= 3;
    if (setup == 4) c.target_batch_norm = "batch";
    if (setup == 5) c.critic_action_layer = 1;
    c.engine = "reference";
    c.seed = 4;
    c.batch_size = 64;
    const int obs = 3, act = paper ? 2 : 1, updates = 10;
    auto reference = test::agent_of(c, obs, act);
    ReferenceUpdate reference_update(*reference);
    auto batched_ptr = test::batched({c}, obs, act, torch::kCPU);
    BatchedDDPG& batched = *batched_ptr;
    auto copy = test::agent_of(c, obs, act);
    batched.copy_agent(0, *copy);
    const auto start = test::nets(*reference);
    for (int i = 0; i < 4; ++i) EXPECT_TRUE(torch::equal(test::nets(*copy)[static_cast<std::size_t>(i)], start[static_cast<std::size_t>(i)]))
        << "agent 0 does not start from its seed's weights";
    for (const auto& b : batches(updates, c.batch_size, obs, act, 11)) {
      reference_update.update(b);
      put_rows(b, batched.minibatch(0));
      batched.update({true});
      const UpdateStats r = reference_update.take_update_stats(0), s = batched.take_update_stats(0);
      EXPECT_EQ(s.updates, 1);
      EXPECT_NEAR(s.critic_loss, r.critic_loss, 1e-4 * (1 + std::abs(r.critic_loss)));
      EXPECT_NEAR(s.actor_loss, r.actor_loss, 1e-4 * (1 + std::abs(r.actor_loss)));
      EXPECT_NEAR(s.mean_q, r.mean_q, 1e-4 * (1 + std::abs(r.mean_q)));
    }
    batched.copy_agent(0, *copy);
    const auto after = test::nets(*copy), ref = test::nets(*reference);
    for (std::size_t i = 0; i < 4; ++i) {
      const double apart = (after[i] - ref[i]).norm().item<double>();
      const double moved = (ref[i] - start[i]).norm().item<double>();
      EXPECT_LE(apart, 2.5e-3 * moved + 6 * updates * kU * ref[i].norm().item<double>()) << "network " << i;
    }
    EXPECT_EQ(copy->critic_adam().step, updates);
  }
}

// A seed's agent is the same, bit for bit, alone or beside others, and an agent
// that does not update this step keeps everything as it was.
// With batch norm too: an agent's running statistics move only with its own minibatches.
TEST(BatchedDDPG, AgentsNeverMix) {
  for (const bool bn : {false, true}) {
  SCOPED_TRACE(bn ? "batch norm" : "no batch norm");
  const auto reference_config = [bn](std::uint64_t seed) { return test::reference_config(seed, bn); };
  const int obs = 3, act = 1;
  const std::vector<Config> three = {reference_config(1), reference_config(2), reference_config(3)};
  auto group_ptr = test::batched(three, obs, act, torch::kCPU), alone_ptr = test::batched({reference_config(2)}, obs, act, torch::kCPU);
  BatchedDDPG &group = *group_ptr, &alone = *alone_ptr;
  const auto data = batches(3 * 6, three[0].batch_size, obs, act, 12);
  for (int u = 0; u < 6; ++u) {
    for (int k = 0; k < 3; ++k) put_rows(data[static_cast<std::size_t>(3 * u + k)], group.minibatch(k));
    put_rows(data[static_cast<std::size_t>(3 * u + 1)], alone.minibatch(0));
    group.update({u % 2 == 0, true, false});  // agent 0 every other step, agent 2 never
    alone.update({true});
  }
  auto a = test::agent_of(reference_config(2), obs, act), b = test::agent_of(reference_config(2), obs, act);
  group.copy_agent(1, *a);
  alone.copy_agent(0, *b);
  for (std::size_t i = 0; i < 4; ++i) EXPECT_TRUE(torch::equal(test::nets(*a)[i], test::nets(*b)[i])) << "network " << i;
  EXPECT_EQ(group.take_update_stats(1).critic_loss, alone.take_update_stats(0).critic_loss);
  // Agent 2 never updated: still its seed's initial agent, Adam untouched.
  auto start = test::agent_of(reference_config(3), obs, act), now = test::agent_of(reference_config(3), obs, act);
  group.copy_agent(2, *now);
  for (std::size_t i = 0; i < 4; ++i) EXPECT_TRUE(torch::equal(test::nets(*now)[i], test::nets(*start)[i]));
  EXPECT_EQ(now->actor_adam().step, 0);
  EXPECT_EQ(group.take_update_stats(2).updates, 0);
  auto zero = test::agent_of(reference_config(1), obs, act);
  group.copy_agent(0, *zero);
  EXPECT_EQ(zero->critic_adam().step, 3);
  if (bn) {  // the critic normalizes twice an update (its loss, the actor's), the actor once
    EXPECT_EQ(zero->critic()->norm[0]->num_batches_tracked.item<std::int64_t>(), 6);
    EXPECT_EQ(zero->actor()->norm[0]->num_batches_tracked.item<std::int64_t>(), 3);
    EXPECT_FALSE(torch::equal(zero->actor()->norm[0]->running_mean, start->actor()->norm[0]->running_mean));
  }
  }
}

// A batched test's episodes side by side: act_rows on [K, rows, obs] gives each row the action act()
// gives it alone, every agent its own actor (batch norm with its running statistics, which the updates
// have moved away from their start), up to the rounding of a product over more rows.
TEST(BatchedDDPG, ActingOnRowsIsActingOnEachRowAlone) {
  for (const bool bn : {false, true}) {
    SCOPED_TRACE(bn ? "batch norm" : "no batch norm");
    const int obs = 3, act = 1, rows = 4;
    const std::vector<Config> three = {test::reference_config(1, bn), test::reference_config(2, bn),
                                       test::reference_config(3, bn)};
    auto group_ptr = test::batched(three, obs, act, torch::kCPU);
    BatchedDDPG& group = *group_ptr;
    const auto data = batches(3 * 4, three[0].batch_size, obs, act, 5);
    for (int u = 0; u < 4; ++u) {
      for (int k = 0; k < 3; ++k) put_rows(data[static_cast<std::size_t>(3 * u + k)], group.minibatch(k));
      group.update({true, true, true});
    }
    std::vector<float> many(3 * rows * obs), many_mu(3 * rows * act);
    for (std::size_t i = 0; i < many.size(); ++i) many[i] = std::sin(0.7f * static_cast<float>(i));
    group.act_rows(many.data(), many_mu.data(), rows);
    std::vector<float> one(3 * obs), one_mu(3 * act);
    for (int r = 0; r < rows; ++r) {
      for (int k = 0; k < 3; ++k) std::copy_n(many.data() + (k * rows + r) * obs, obs, one.data() + k * obs);
      group.act(one.data(), one_mu.data());
      for (int k = 0; k < 3; ++k)
        EXPECT_NEAR(many_mu[static_cast<std::size_t>(k * rows + r)], one_mu[static_cast<std::size_t>(k)], 1e-6)
            << "agent " << k << " row " << r;
    }
    // Each agent's rows are its own: the three actors differ (their seeds), so a row through another
    // agent's actor would not be near its own.
    EXPECT_GT(std::abs(many_mu[0] - many_mu[static_cast<std::size_t>(rows)]) +
                  std::abs(many_mu[static_cast<std::size_t>(rows)] - many_mu[static_cast<std::size_t>(2 * rows)]),
              1e-4);
    EXPECT_NE(group.graph_status().find("acting on 4 rows"), std::string::npos) << group.graph_status();
  }
}

// A sweep trains as one group: agents that differ in actor_lr, critic_lr and tau
// (each agent's own, as [K] tensors) train each exactly as they do alone, and
// the values really reach the update (same seed, same data, another value: other networks).
TEST(BatchedDDPG, AMixedGroupTrainsEachAgentAsItTrainsAlone) {
  const int obs = 3, act = 1, updates = 5;
  std::vector<Config> mixed = {test::reference_config(1), test::reference_config(1), test::reference_config(1),
                               test::reference_config(1)};
  mixed[1].actor_lr *= 3;
  mixed[2].critic_lr *= 3;
  mixed[3].tau *= 5;
  auto group_ptr = test::batched(mixed, obs, act, torch::kCPU);
  BatchedDDPG& group = *group_ptr;
  std::vector<std::unique_ptr<BatchedDDPG>> alone;
  for (const auto& c : mixed) alone.push_back(test::batched({c}, obs, act, torch::kCPU));
  const auto data = batches(updates, mixed[0].batch_size, obs, act, 14);
  for (int u = 0; u < updates; ++u) {
    for (std::int64_t k = 0; k < 4; ++k) {
      put_rows(data[static_cast<std::size_t>(u)], group.minibatch(k));  // the same data: only the values differ
      put_rows(data[static_cast<std::size_t>(u)], alone[static_cast<std::size_t>(k)]->minibatch(0));
      alone[static_cast<std::size_t>(k)]->update({true});
    }
    group.update({true, true, true, true});
  }
  std::vector<std::vector<torch::Tensor>> in_group;
  for (std::int64_t k = 0; k < 4; ++k) {
    const auto& c = mixed[static_cast<std::size_t>(k)];
    auto a = test::agent_of(c, obs, act), b = test::agent_of(c, obs, act);
    group.copy_agent(k, *a);
    alone[static_cast<std::size_t>(k)]->copy_agent(0, *b);
    for (std::size_t i = 0; i < 4; ++i)
      EXPECT_TRUE(torch::equal(test::nets(*a)[i], test::nets(*b)[i])) << "agent " << k << ", network " << i;
    in_group.push_back(test::nets(*a));
  }
  // Each changed value reaches the update: the agent's networks differ from agent 0's (same seed, same data).
  for (std::size_t k = 1; k < 4; ++k) {
    bool same = true;
    for (std::size_t i = 0; i < 4; ++i) same = same && torch::equal(in_group[k][i], in_group[0][i]);
    EXPECT_FALSE(same) << "agent " << k << " trained as if its value were agent 0's";
  }
}

TEST(BatchedDDPG, AnAgentMovesToAnAgentStateAndBack) {
  const int obs = 2, act = 1;
  Config c = test::reference_config(5);
  c.env = "MountainCarContinuous-v0";
  c.actor_lr = 2e-3;  // agent 0's own, which its state must carry
  auto group_ptr = test::batched({c, test::reference_config(6)}, obs, act, torch::kCPU);
  BatchedDDPG& group = *group_ptr;
  for (const auto& b : batches(2, c.batch_size, obs, act, 13)) {
    put_rows(b, group.minibatch(0));
    put_rows(b, group.minibatch(1));
    group.update({true, true});
  }
  auto out = test::agent_of(c, obs, act);
  group.copy_agent(0, *out);
  EXPECT_EQ(out->actor_adam().lr, 2e-3);
  // Into agent 1's place, then out again: everything the checkpoint holds comes back.
  group.load_agent(1, *out);
  const AgentState& back = group.agent(1);
  for (std::size_t i = 0; i < 4; ++i) EXPECT_TRUE(torch::equal(test::nets(back)[i], test::nets(*out)[i]));
  for (const auto* adam : {&back.critic_adam(), &back.actor_adam()}) {
    const AdamState& want = adam == &back.critic_adam() ? out->critic_adam() : out->actor_adam();
    EXPECT_EQ(adam->step, 2);
    for (std::size_t p = 0; p < adam->exp_avg.size(); ++p) {
      EXPECT_TRUE(torch::equal(adam->exp_avg[p], want.exp_avg[p]));
      EXPECT_TRUE(torch::equal(adam->exp_avg_sq[p], want.exp_avg_sq[p]));
    }
  }
  EXPECT_EQ(back.sums().count, 2);
  EXPECT_EQ(back.sums().critic_loss.item<float>(), out->sums().critic_loss.item<float>());
  EXPECT_EQ(back.actor_adam().lr, test::reference_config(6).actor_lr) << "agent 1 keeps its own learning rate";
}


// batch_norm_each's two forms against BatchNorm1d (the reference's layer) run on each agent alone: the
// output, the gradients of input, scale and shift, and the running statistics of the agents `track` marks,
// the others' bit for bit as they were; then eval mode. The one-call form is CUDA's (fused_batch_norm);
// here it runs on the CPU, where training keeps the written-out form.
TEST(BatchNormEach, BothFormsAreEachAgentsBatchNorm1dAndMoveOnlyTheMarkedStatistics) {
  const std::int64_t k = 3, n = 16, f = 5;
  const double momentum = 0.1, eps = 1e-5;
  torch::manual_seed(3);
  const auto x0 = torch::randn({k, n, f}) * 2 + 1, gamma0 = torch::rand({k, f}) + 0.5, beta0 = torch::randn({k, f});
  const auto mean0 = torch::randn({k, f}), var0 = torch::rand({k, f}) + 0.5, upstream = torch::randn({k, n, f});
  const auto track = torch::tensor(std::vector<int>{1, 0, 1}).to(torch::kBool);
  for (bool one_call : {true, false}) {
    SCOPED_TRACE(one_call ? "one call" : "written out");
    auto x = x0.clone().requires_grad_(true), gamma = gamma0.clone().requires_grad_(true);
    auto beta = beta0.clone().requires_grad_(true);
    auto mean = mean0.clone(), var = var0.clone();
    const auto y = batch_norm_each(x, gamma, beta, mean, var, track, momentum, eps, one_call);
    (y * upstream).sum().backward();
    const auto eval = batch_norm_each(x0, gamma0, beta0, mean, var, {}, momentum, eps, one_call);
    for (std::int64_t a = 0; a < k; ++a) {
      SCOPED_TRACE("agent " + std::to_string(a));
      torch::nn::BatchNorm1d bn(torch::nn::BatchNorm1dOptions(f).momentum(momentum).eps(eps));
      {
        torch::NoGradGuard no_grad;
        bn->weight.copy_(gamma0[a]);
        bn->bias.copy_(beta0[a]);
        bn->running_mean.copy_(mean0[a]);
        bn->running_var.copy_(var0[a]);
      }
      auto xa = x0[a].clone().requires_grad_(true);
      const auto ya = bn->forward(xa);
      (ya * upstream[a]).sum().backward();
      EXPECT_TRUE(torch::allclose(y[a], ya, 1e-5, 1e-6));
      EXPECT_TRUE(torch::allclose(x.grad()[a], xa.grad(), 1e-4, 1e-5));
      EXPECT_TRUE(torch::allclose(gamma.grad()[a], bn->weight.grad(), 1e-5, 1e-5));
      EXPECT_TRUE(torch::allclose(beta.grad()[a], bn->bias.grad(), 1e-5, 1e-5));
      if (track[a].item<bool>()) {
        EXPECT_TRUE(torch::allclose(mean[a], bn->running_mean, 1e-6, 1e-7));
        EXPECT_TRUE(torch::allclose(var[a], bn->running_var, 1e-6, 1e-7));
      } else {
        EXPECT_TRUE(torch::equal(mean[a], mean0[a])) << "an agent that was not tracked moved its running mean";
        EXPECT_TRUE(torch::equal(var[a], var0[a])) << "an agent that was not tracked moved its running variance";
      }
      bn->eval();
      {
        torch::NoGradGuard no_grad;  // eval mode against the statistics as batch_norm_each left them
        bn->running_mean.copy_(mean[a]);
        bn->running_var.copy_(var[a]);
      }
      EXPECT_TRUE(torch::allclose(eval[a], bn->forward(x0[a]), 1e-5, 1e-6));
    }
  }
}

// Batch norm trains in groups: a group of the paper preset is batched.
TEST(BatchedDDPG, TrainsBatchNormInGroups) {
  const Config c = paper_preset();
  EXPECT_EQ(BatchedDDPG::declines(actor_spec(c, 3, 1), critic_spec(c, 3, 1)), "");
  EXPECT_EQ(choose_update(c, torch::kCPU, /*group=*/true).path, UpdatePath::kBatched);
}

// A batch-norm agent moves out of its group into a group of its own (what a regrouped tail does), running
// statistics and batch counts with it, and trains on there bit for bit as it would have in the first.
TEST(BatchedDDPG, ABatchNormAgentMovesToAnotherGroupAndTrainsOnAlike) {
  const int obs = 3, act = 2;
  Config c = paper_preset();
  c.batch_size = 64;
  c.seed = 7;
  Config d = c;
  d.seed = 8;
  auto group = test::batched({c, d}, obs, act, torch::kCPU);
  const auto data = batches(6, c.batch_size, obs, act, 21);
  const auto step = [&](Update& u, std::int64_t agents, std::size_t i) {
    for (std::int64_t k = 0; k < agents; ++k) put_rows(data[i], u.minibatch(k));
    u.update(std::vector<bool>(static_cast<std::size_t>(agents), true));
  };
  for (std::size_t i = 0; i < 3; ++i) step(*group, 2, i);
  auto moved = make_batched_update({&group->agent(1)}, torch::kCPU);
  for (std::size_t i = 3; i < 6; ++i) {
    step(*group, 2, i);
    step(*moved, 1, i);
  }
  auto stayed = test::agent_of(d, obs, act), went = test::agent_of(d, obs, act), start = test::agent_of(d, obs, act);
  group->copy_agent(1, *stayed);
  went->assign(moved->agent(0));
  for (std::size_t i = 0; i < 4; ++i) EXPECT_TRUE(torch::equal(test::nets(*stayed)[i], test::nets(*went)[i])) << "network " << i;
  EXPECT_EQ(went->critic()->norm[0]->num_batches_tracked.item<std::int64_t>(), 12);
  EXPECT_FALSE(torch::equal(went->critic_target()->norm[0]->running_var, start->critic_target()->norm[0]->running_var));
}

// ---- the capture and its fallback, with a stand-in for CUDA's graph API -----------------------

// Records the work at capture and runs it at replay, as a graph would; or fails the way a
// capture can fail (throws), or replays something else than it recorded (a replay that disagrees).
class StandInGraphs final : public GraphApi {
 public:
  enum class Fault { kNone, kCaptureThrows, kReplayDiffers };
  explicit StandInGraphs(Fault fault, int* captures) : fault_(fault), captures_(captures) {}
  void run(const std::function<void()>& work) override { work(); }
  void capture(const std::function<void()>& work) override {
    ++*captures_;
    if (fault_ == Fault::kCaptureThrows) throw std::runtime_error("operation not permitted when stream is capturing\nmore");
    recorded_ = work;
  }
  void replay() override {
    recorded_();
    if (fault_ == Fault::kReplayDiffers) recorded_();  // one step too many: no longer the work as it is
  }
  std::string name() const override { return "stand-in graphs"; }

 private:
  Fault fault_;
  int* captures_;
  std::function<void()> recorded_;
};

struct Trained {
  std::vector<std::vector<torch::Tensor>> nets;  // per agent: the four networks
  std::vector<std::string> warnings;
  bool captured = false;
  int captures = 0;
  std::string status;
};

// Three agents, 8 updates (some agents idle) and acting after each, through the given graphs.
Trained train_three(std::optional<StandInGraphs::Fault> fault) {
  std::vector<Config> configs = {test::reference_config(1), test::reference_config(2), test::reference_config(3)};
  for (auto& c : configs) c.batch_size = 32;
  Trained out;
  GraphOptions g;
  g.warn = [&out](const std::string& m) { out.warnings.push_back(m); };
  if (fault) g.api = [f = *fault, &out] { return std::make_unique<StandInGraphs>(f, &out.captures); };
  auto agents_ptr = test::batched(configs, 3, 1, torch::kCPU, g);
  BatchedDDPG& agents = *agents_ptr;
  const auto data = batches(3 * 8, 32, 3, 1, 7);
  std::vector<float> obs = {0.1f, -0.2f, 0.3f, 0.5f, 0.4f, -1.0f, 0.0f, 0.9f, 0.2f}, acts(3);
  for (int u = 0; u < 8; ++u) {
    for (int k = 0; k < 3; ++k) put_rows(data[static_cast<std::size_t>(3 * u + k)], agents.minibatch(k));
    agents.update({true, u % 3 != 1, u > 2});
    agents.act(obs.data(), acts.data());
    obs[0] = acts[0];
  }
  for (int k = 0; k < 3; ++k) {
    auto a = test::agent_of(configs[static_cast<std::size_t>(k)], 3, 1);
    agents.copy_agent(k, *a);
    out.nets.push_back(test::nets(*a));
  }
  out.captured = agents.update_captured();
  out.status = agents.graph_status();
  return out;
}

void expect_same_training(const Trained& a, const Trained& b) {
  for (std::size_t k = 0; k < a.nets.size(); ++k)
    for (std::size_t i = 0; i < 4; ++i) EXPECT_TRUE(torch::equal(a.nets[k][i], b.nets[k][i])) << "agent " << k << " net " << i;
}

TEST(GraphedCall, ACapturedUpdateTrainsExactlyAsTheUpdateRunAsItIs) {
  const Trained eager = train_three(std::nullopt);
  EXPECT_FALSE(eager.captured);
  EXPECT_NE(eager.status.find("run as it is"), std::string::npos) << eager.status;
  const Trained graphed = train_three(StandInGraphs::Fault::kNone);
  EXPECT_TRUE(graphed.captured);
  EXPECT_EQ(graphed.captures, 2);  // the update and acting, once each
  EXPECT_TRUE(graphed.warnings.empty());
  EXPECT_NE(graphed.status.find("stand-in graphs: captured, checked, replayed"), std::string::npos) << graphed.status;
  expect_same_training(graphed, eager);
}

TEST(GraphedCall, AFailedCaptureFallsBackWithOneWarningAndTrainingGoesOn) {
  const Trained eager = train_three(std::nullopt);
  const Trained failed = train_three(StandInGraphs::Fault::kCaptureThrows);
  EXPECT_FALSE(failed.captured);
  EXPECT_EQ(failed.captures, 2);  // tried once per call, never again
  ASSERT_EQ(failed.warnings.size(), 2u);  // the update's and acting's, one line each
  for (const auto& w : failed.warnings) {
    EXPECT_NE(w.find("stand-in graphs off, the capture failed: operation not permitted when stream is capturing"),
              std::string::npos) << w;
    EXPECT_EQ(w.find('\n'), std::string::npos) << w;
  }
  EXPECT_EQ(failed.warnings[0].rfind("the update: ", 0), 0u) << failed.warnings[0];
  EXPECT_NE(failed.status.find("run as it is: stand-in graphs off"), std::string::npos) << failed.status;
  expect_same_training(failed, eager);  // the step of the failed capture happened once, as it is
}

TEST(GraphedCall, AReplayThatDisagreesWithTheUpdateAsItIsIsDiscarded) {
  const Trained eager = train_three(std::nullopt);
  const Trained wrong = train_three(StandInGraphs::Fault::kReplayDiffers);
  EXPECT_FALSE(wrong.captured);
  ASSERT_EQ(wrong.warnings.size(), 1u) << "acting is idempotent: replaying it twice agrees";
  EXPECT_NE(wrong.warnings[0].find("the update: stand-in graphs off, the first replay differs from the work run as it is"),
            std::string::npos) << wrong.warnings[0];
  expect_same_training(wrong, eager);
}
}  // namespace
}  // namespace ddpg
