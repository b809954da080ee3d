#include <gtest/gtest.h>
#include <torch/torch.h>

#include "ddpg/networks.h"

namespace ddpg {
namespace {

std::vector<std::string> names(const torch::nn::Module& m) {
  std::vector<std::string> out;
  for (const auto& p : m.named_parameters()) out.push_back(p.key());
  return out;
}

TEST(Networks, ActorShapesAndNamesMatchReportModel) {
  torch::manual_seed(0);
  Actor actor(3, 1);
  EXPECT_EQ(names(*actor), (std::vector<std::string>{"linear1.weight", "linear1.bias", "linear2.weight",
                                                     "linear2.bias", "linear3.weight", "linear3.bias"}));
  EXPECT_EQ(actor->linear1->weight.sizes(), (std::vector<std::int64_t>{256, 3}));
  EXPECT_EQ(actor->linear2->weight.sizes(), (std::vector<std::int64_t>{64, 256}));
  EXPECT_EQ(actor->linear3->weight.sizes(), (std::vector<std::int64_t>{1, 64}));
  const auto y = actor->forward(torch::randn({5, 3}) * 100);
  EXPECT_EQ(y.sizes(), (std::vector<std::int64_t>{5, 1}));
  EXPECT_LE(y.abs().max().item<float>(), 1.0f);  // tanh output
}

TEST(Networks, ActorIsReluReluTanh) {
  torch::manual_seed(1);
  Actor actor(2, 2, std::vector<std::int64_t>{4, 3});
  const auto x = torch::randn({6, 2});
  auto h = torch::relu(torch::mm(x, actor->linear1->weight.t()) + actor->linear1->bias);
  h = torch::relu(torch::mm(h, actor->linear2->weight.t()) + actor->linear2->bias);
  const auto expected = torch::tanh(torch::mm(h, actor->linear3->weight.t()) + actor->linear3->bias);
  EXPECT_TRUE(torch::allclose(actor->forward(x), expected, 1e-6, 1e-6));
}

TEST(Networks, CriticTakesConcatAtFirstLayer) {
  torch::manual_seed(2);
  Critic critic(3, 1);
  EXPECT_EQ(critic->linear1->weight.sizes(), (std::vector<std::int64_t>{256, 4}));
  EXPECT_EQ(critic->linear3->weight.sizes(), (std::vector<std::int64_t>{1, 64}));
  const auto s = torch::randn({7, 3}), a = torch::randn({7, 1});
  auto h = torch::relu(torch::mm(torch::cat({s, a}, 1), critic->linear1->weight.t()) + critic->linear1->bias);
  h = torch::relu(torch::mm(h, critic->linear2->weight.t()) + critic->linear2->bias);
  const auto expected = torch::mm(h, critic->linear3->weight.t()) + critic->linear3->bias;
  EXPECT_TRUE(torch::allclose(critic->forward(s, a), expected, 1e-5, 1e-6));
}

TEST(Networks, PaperCriticTakesActionAtSecondLayer) {
  torch::manual_seed(3);
  Critic critic(3, 1, std::vector<std::int64_t>{400, 300}, /*action_layer=*/2, /*final_layer_init=*/3e-3);
  EXPECT_EQ(critic->linear1->weight.sizes(), (std::vector<std::int64_t>{400, 3}));
  EXPECT_EQ(critic->linear2->weight.sizes(), (std::vector<std::int64_t>{300, 401}));
  EXPECT_LE(critic->linear3->weight.abs().max().item<float>(), 3e-3f);
  EXPECT_LE(critic->linear3->bias.abs().max().item<float>(), 3e-3f);
  EXPECT_EQ(critic->forward(torch::randn({2, 3}), torch::randn({2, 1})).sizes(), (std::vector<std::int64_t>{2, 1}));
}

TEST(Networks, DefaultInitIsPyTorchLinear) {
  // nn.Linear: W, b ~ U(+-1/sqrt(fan_in)).
  torch::manual_seed(4);
  Actor actor(3, 1);
  EXPECT_LE(actor->linear1->weight.abs().max().item<float>(), 1.0f / std::sqrt(3.0f));
  EXPECT_GT(actor->linear1->weight.abs().max().item<float>(), 0.5f);
  EXPECT_LE(actor->linear2->bias.abs().max().item<float>(), 1.0f / 16.0f);
}

TEST(Networks, SoftUpdateArithmetic) {
  torch::manual_seed(5);
  const std::vector<std::int64_t> h{3, 3};
  Actor target(2, 1, h), source(2, 1, h);
  std::vector<torch::Tensor> before;
  for (const auto& p : target->parameters()) before.push_back(p.detach().clone());
  soft_update(*target, *source, 0.01);
  const auto t = target->parameters(), s = source->parameters();
  for (std::size_t i = 0; i < t.size(); ++i)
    EXPECT_TRUE(torch::allclose(t[i], 0.01 * s[i] + 0.99 * before[i], 1e-6, 1e-7)) << i;
  soft_update(*target, *source, 1.0);
  for (std::size_t i = 0; i < t.size(); ++i) EXPECT_TRUE(torch::equal(t[i], s[i]));
  Actor other(2, 1, std::vector<std::int64_t>{3, 3});
  hard_update(*other, *source);
  for (std::size_t i = 0; i < t.size(); ++i) EXPECT_TRUE(torch::equal(other->parameters()[i], s[i]));
}

// layers() lists the registered layers in order, with the activations forward() applies
// (cpu_engine_test.cpp checks that the engine computes the same function from it).
TEST(Networks, LayersDescribeTheRegisteredModules) {
  Actor actor(3, 1);
  const auto a = actor->layers();
  ASSERT_EQ(a.layers.size(), 3u);
  EXPECT_EQ(a.layers[0].linear.get(), actor->linear1.get());
  EXPECT_EQ(a.layers[2].linear.get(), actor->linear3.get());
  EXPECT_EQ(a.layers[2].activation, Activation::kTanh);
  EXPECT_EQ(a.second_input_layer, -1);
  Critic report(3, 1), paper(3, 1, std::vector<std::int64_t>{400, 300}, 2);
  EXPECT_EQ(report->layers().second_input_layer, 0);
  EXPECT_EQ(paper->layers().second_input_layer, 1);
  EXPECT_EQ(report->layers().layers[2].activation, Activation::kNone);
}

}  // namespace
}  // namespace ddpg
