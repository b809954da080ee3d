#include <gtest/gtest.h>
#include <torch/torch.h>

#include "ddpg/base/config.h"
#include "ddpg/agent/networks.h"
#include "agents.h"

namespace ddpg {
namespace {

using test::make_actor;
using test::make_critic;

std::vector<std::string> names(const torch::nn::Module& m) {
  std::vector<std::string> out;
  for (const auto& p : m.named_parameters()) out.push_back(p.key());
  return out;
}

TEST(Networks, ActorShapesAndNamesMatchReportModel) {
  torch::manual_seed(0);
  Actor actor = make_actor(3, 1);
  EXPECT_EQ(names(*actor), (std::vector<std::string>{"linear1.weight", "linear1.bias", "linear2.weight",
                                                     "linear2.bias", "linear3.weight", "linear3.bias"}));
  EXPECT_EQ(actor->linear[0]->weight.sizes(), (std::vector<std::int64_t>{256, 3}));
  EXPECT_EQ(actor->linear[1]->weight.sizes(), (std::vector<std::int64_t>{64, 256}));
  EXPECT_EQ(actor->linear[2]->weight.sizes(), (std::vector<std::int64_t>{1, 64}));
  const auto y = actor->forward(torch::randn({5, 3}) * 100);
  EXPECT_EQ(y.sizes(), (std::vector<std::int64_t>{5, 1}));
  EXPECT_LE(y.abs().max().item<float>(), 1.0f);  // tanh output
}

TEST(Networks, ActorIsReluReluTanh) {
  torch::manual_seed(1);
  Actor actor = make_actor(2, 2, {4, 3});
  const auto x = torch::randn({6, 2});
  auto h = torch::relu(torch::mm(x, actor->linear[0]->weight.t()) + actor->linear[0]->bias);
  h = torch::relu(torch::mm(h, actor->linear[1]->weight.t()) + actor->linear[1]->bias);
  const auto expected = torch::tanh(torch::mm(h, actor->linear[2]->weight.t()) + actor->linear[2]->bias);
  EXPECT_TRUE(torch::allclose(actor->forward(x), expected, 1e-6, 1e-6));
}

TEST(Networks, CriticTakesConcatAtFirstLayer) {
  torch::manual_seed(2);
  Critic critic = make_critic(3, 1);
  EXPECT_EQ(critic->linear[0]->weight.sizes(), (std::vector<std::int64_t>{256, 4}));
  EXPECT_EQ(critic->linear[2]->weight.sizes(), (std::vector<std::int64_t>{1, 64}));
  const auto s = torch::randn({7, 3}), a = torch::randn({7, 1});
  auto h = torch::relu(torch::mm(torch::cat({s, a}, 1), critic->linear[0]->weight.t()) + critic->linear[0]->bias);
  h = torch::relu(torch::mm(h, critic->linear[1]->weight.t()) + critic->linear[1]->bias);
  const auto expected = torch::mm(h, critic->linear[2]->weight.t()) + critic->linear[2]->bias;
  EXPECT_TRUE(torch::allclose(critic->forward(s, a), expected, 1e-5, 1e-6));
}

TEST(Networks, PaperCriticTakesActionAtSecondLayer) {
  torch::manual_seed(3);
  Critic critic = make_critic(3, 1, {400, 300}, /*action_layer=*/2, /*final_layer_init=*/3e-3);
  EXPECT_EQ(critic->linear[0]->weight.sizes(), (std::vector<std::int64_t>{400, 3}));
  EXPECT_EQ(critic->linear[1]->weight.sizes(), (std::vector<std::int64_t>{300, 401}));
  EXPECT_LE(critic->linear[2]->weight.abs().max().item<float>(), 3e-3f);
  EXPECT_LE(critic->linear[2]->bias.abs().max().item<float>(), 3e-3f);
  EXPECT_EQ(critic->forward(torch::randn({2, 3}), torch::randn({2, 1})).sizes(), (std::vector<std::int64_t>{2, 1}));
}

TEST(Networks, DefaultInitIsPyTorchLinear) {
  // nn.Linear: W, b ~ U(+-1/sqrt(fan_in)).
  torch::manual_seed(4);
  Actor actor = make_actor(3, 1);
  EXPECT_LE(actor->linear[0]->weight.abs().max().item<float>(), 1.0f / std::sqrt(3.0f));
  EXPECT_GT(actor->linear[0]->weight.abs().max().item<float>(), 0.5f);
  EXPECT_LE(actor->linear[1]->bias.abs().max().item<float>(), 1.0f / 16.0f);
}

TEST(Networks, SoftUpdateArithmetic) {
  torch::manual_seed(5);
  const std::vector<std::int64_t> h{3, 3};
  Actor target = make_actor(2, 1, h), source = make_actor(2, 1, h);
  std::vector<torch::Tensor> before;
  for (const auto& p : target->parameters()) before.push_back(p.detach().clone());
  soft_update(*target, *source, 0.01);
  const auto t = target->parameters(), s = source->parameters();
  for (std::size_t i = 0; i < t.size(); ++i)
    EXPECT_TRUE(torch::allclose(t[i], 0.01 * s[i] + 0.99 * before[i], 1e-6, 1e-7)) << i;
  soft_update(*target, *source, 1.0);
  for (std::size_t i = 0; i < t.size(); ++i) EXPECT_TRUE(torch::equal(t[i], s[i]));
  Actor other = make_actor(2, 1, {3, 3});
  hard_update(*other, *source);
  for (std::size_t i = 0; i < t.size(); ++i) EXPECT_TRUE(torch::equal(other->parameters()[i], s[i]));
}

// The spec is the one source of the shapes: what it says of each layer is the registered module's
// shape, for any number of hidden layers (cpu_engine_test.cpp checks that the engine computes the same
// function from it).
TEST(Networks, TheSpecDescribesTheRegisteredModules) {
  for (const std::vector<std::int64_t>& hidden : {std::vector<std::int64_t>{256, 64}, {32}, {16, 8, 4}, {}}) {
    SCOPED_TRACE(testing::Message() << hidden.size() << " hidden layers");
    Actor actor = make_actor(3, 2, hidden);
    const NetworkSpec& a = actor->spec;
    ASSERT_EQ(actor->linear.size(), hidden.size() + 1);
    std::int64_t count = 0;
    for (std::size_t l = 0; l < a.layer_count(); ++l) {
      EXPECT_EQ(actor->linear[l]->weight.sizes(), (std::vector<std::int64_t>{a.layer_output(l), a.layer_in(l)}));
      EXPECT_EQ(a.activation(l), l + 1 == a.layer_count() ? Activation::kTanh : Activation::kRelu);
    }
    for (const auto& p : actor->parameters()) count += p.numel();
    EXPECT_EQ(a.parameter_count(), count);
    EXPECT_EQ(actor->forward(torch::randn({5, 3})).sizes(), (std::vector<std::int64_t>{5, 2}));
  }
  Critic report = make_critic(3, 1), paper = make_critic(3, 1, {400, 300}, 2), deep = make_critic(3, 1, {8, 8, 8}, 3);
  EXPECT_EQ(report->spec.second_input_layer, 0);
  EXPECT_EQ(report->spec.layer_in(0), 4);
  EXPECT_EQ(paper->spec.second_input_layer, 1);
  EXPECT_EQ(paper->spec.layer_in(1), 401);
  EXPECT_EQ(deep->linear[2]->weight.size(1), 9);
  EXPECT_EQ(report->spec.activation(2), Activation::kNone);
  Critic bn = make_critic(3, 1, {400, 300}, 2, 3e-3, /*batch_norm=*/true);
  std::int64_t count = 0;
  for (const auto& p : bn->parameters()) count += p.numel();
  EXPECT_EQ(bn->spec.parameter_count(), count);
}

// The paper's batch normalization: the state input and every actor layer's input; the critic's
// layers up to the action, on their own part of the input (before the action joins).
TEST(Networks, BatchNormWhereThePaperPutsIt) {
  torch::manual_seed(6);
  Actor actor = make_actor(3, 1, {8, 5}, /*bn=*/true);
  EXPECT_EQ(names(*actor), (std::vector<std::string>{"linear1.weight", "linear1.bias", "bn1.weight", "bn1.bias",
                                                     "linear2.weight", "linear2.bias", "bn2.weight", "bn2.bias",
                                                     "linear3.weight", "linear3.bias", "bn3.weight", "bn3.bias"}));
  EXPECT_EQ(actor->norm[0]->running_mean.size(0), 3);  // bn1 normalizes the state
  EXPECT_EQ(actor->norm[2]->running_mean.size(0), 5);
  Critic paper = make_critic(3, 1, {8, 5}, 2, 3e-3, true), report = make_critic(3, 1, {8, 5}, 1, 0.0, true);
  std::vector<std::string> paper_norms, report_norms;
  for (const auto& p : paper->named_parameters())
    if (p.key().rfind("bn", 0) == 0) paper_norms.push_back(p.key());
  for (const auto& p : report->named_parameters())
    if (p.key().rfind("bn", 0) == 0) report_norms.push_back(p.key());
  EXPECT_EQ(paper_norms, (std::vector<std::string>{"bn1.weight", "bn1.bias", "bn2.weight", "bn2.bias"}));
  EXPECT_EQ(report_norms, (std::vector<std::string>{"bn1.weight", "bn1.bias"}));
  EXPECT_EQ(paper->norm[1]->running_mean.size(0), 8);  // the first layer's output, without the action

  // Train mode: each minibatch's statistics (and the running ones move); eval: the running ones.
  const auto s = torch::randn({16, 3}) * 3 + 1, a = torch::randn({16, 1});
  auto manual = [&](bool train) {
    auto norm = [&](const torch::nn::BatchNorm1d& bn, const torch::Tensor& x) {
      const auto mean = train ? x.mean(0) : bn->running_mean;
      const auto var = train ? x.var(0, /*unbiased=*/false) : bn->running_var;
      return (x - mean) / torch::sqrt(var + bn->options.eps()) * bn->weight + bn->bias;
    };
    auto h = torch::relu(paper->linear[0](norm(paper->norm[0], s)));
    h = torch::relu(paper->linear[1](torch::cat({norm(paper->norm[1], h), a}, 1)));
    return paper->linear[2](h);
  };
  paper->train();
  const auto expected_train = manual(true);
  const auto before = paper->norm[0]->running_mean.clone();
  EXPECT_TRUE(torch::allclose(paper->forward(s, a), expected_train, 1e-5, 1e-6));
  EXPECT_FALSE(torch::equal(paper->norm[0]->running_mean, before));
  paper->eval();
  const auto expected_eval = manual(false);
  const auto after = paper->norm[0]->running_mean.clone();
  EXPECT_TRUE(torch::allclose(paper->forward(s, a), expected_eval, 1e-5, 1e-6));
  EXPECT_TRUE(torch::equal(paper->norm[0]->running_mean, after));
}

TEST(Networks, TargetsFollowTheRunningStatisticsToo) {
  torch::manual_seed(7);
  Actor target = make_actor(3, 1, {4, 4}, true), source = make_actor(3, 1, {4, 4}, true);
  source->train();
  source->forward(torch::randn({10, 3}) + 2);  // moves source's running statistics
  hard_update(*target, *source);
  EXPECT_TRUE(torch::equal(target->norm[0]->running_mean, source->norm[0]->running_mean));
  const auto t0 = target->norm[1]->running_var.clone();
  source->forward(torch::randn({10, 3}) - 2);
  soft_update(*target, *source, 0.1);
  EXPECT_TRUE(torch::allclose(target->norm[1]->running_var, 0.1 * source->norm[1]->running_var + 0.9 * t0, 1e-6, 1e-7));
}

}  // namespace
}  // namespace ddpg
