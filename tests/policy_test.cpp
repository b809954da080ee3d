#include <cmath>
#include <filesystem>
#include <functional>
#include <fstream>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "ddpg/train/build_info.h"
#include "ddpg/base/errors.h"
#include "ddpg/policy/policy.h"
#include "agents.h"
#include "test_util.h"

namespace ddpg {
namespace {

PolicyMetadata pendulum_metadata(bool scale, bool clip) {
  PolicyMetadata m;
  m.env_id = "Pendulum-v1";
  m.observation_size = 3;
  m.action_size = 1;
  m.action_low = {-2.0};
  m.action_high = {2.0};
  m.scale_actions = scale;
  m.clip_actions = clip;
  m.preset = "report";
  m.config_toml = "preset = \"report\"\n";
  m.seed = 9;
  m.training_steps = 123;
  m.training_episodes = 4;
  m.final_test_return = -150.5;
  m.torch_version = build_info().torch_version;
  return m;
}

std::string exported(const std::string& name, Actor& actor, bool scale, bool clip) {
  const std::string path = test::temp_dir("policy_" + name) + "/actor.pt";
  export_actor(actor, ActionMap(Box{{-2.0}, {2.0}}, scale, clip), pendulum_metadata(scale, clip), path);
  return path;
}

std::string error_of(const std::function<void()>& f) { return test::error_of<Error>(f); }

TEST(Policy, ExportedMatchesLiveActorOn1000Observations) {
  torch::manual_seed(10);
  Actor actor = test::make_actor(3, 1);
  for (const bool scale : {false, true}) {
    Policy policy = Policy::load(exported(scale ? "scaled" : "plain", actor, scale, scale));
    const auto obs = torch::randn({1000, 3}) * 3;
    torch::NoGradGuard ng;
    auto live = actor->forward(obs);
    if (scale) live = live * 2.0;  // low + (a + 1)/2 (high - low) with bounds +-2
    const double diff = (policy.forward(obs) - live).abs().max().item<double>();
    EXPECT_LE(diff, 1e-6) << "scale=" << scale;
    // 1-D input gives a 1-D action.
    EXPECT_EQ(policy.forward(obs[0]).sizes(), (std::vector<std::int64_t>{1}));
    const auto a = policy.act({0.3f, -0.2f, 1.0f});
    EXPECT_NEAR(a[0], (scale ? 2.0 : 1.0) * actor->forward(torch::tensor({{0.3f, -0.2f, 1.0f}}))[0][0].item<double>(), 1e-6);
  }
}

// With batch normalization the file holds the running statistics and normalizes with them, as the
// trained actor does in eval mode (up to rounding: TorchScript's executor rewrites some ops). What the
// trainer's test episodes act through, Policy::of_actor, is the file's module bit for bit.
TEST(Policy, AnExportedBatchNormActorActsAsTheTrainedOneInEvalMode) {
  torch::manual_seed(12);
  Actor actor = test::make_actor(3, 1, {16, 8}, /*batch_norm=*/true);
  actor->train();
  for (int i = 0; i < 5; ++i) actor->forward(torch::randn({32, 3}) * 2 + 1);  // running statistics away from 0, 1
  Policy policy = Policy::load(exported("bn", actor, false, false));
  Policy in_memory = Policy::of_actor(actor, ActionMap(Box{{-2.0}, {2.0}}, false, false), pendulum_metadata(false, false));
  const auto obs = torch::randn({200, 3}) * 2;
  torch::NoGradGuard ng;
  actor->eval();
  for (int call = 0; call < 4; ++call) {  // the executor's first (profiling) calls and the optimized ones
    const auto from_file = policy.forward(obs);
    EXPECT_TRUE(torch::equal(from_file, in_memory.forward(obs))) << "call " << call;
    EXPECT_TRUE(torch::allclose(from_file, actor->forward(obs), 1e-6, 1e-6)) << "call " << call;
  }
  actor->train();
  EXPECT_FALSE(torch::allclose(policy.forward(obs), actor->forward(obs), 1e-3, 1e-3));  // train mode: each batch's statistics
  std::vector<std::string> children;
  for (const auto& c : policy.module().named_children()) children.push_back(c.name);
  EXPECT_EQ(children, (std::vector<std::string>{"linear1", "bn1", "linear2", "bn2", "linear3", "bn3"}));
}

TEST(Policy, MetadataTravelsInsideTheFile) {
  torch::manual_seed(11);
  Actor actor = test::make_actor(3, 1);
  Policy policy = Policy::load(exported("meta", actor, false, false));
  const PolicyMetadata& m = policy.metadata();
  EXPECT_EQ(m.format_version, PolicyMetadata::kFormatVersion);
  EXPECT_EQ(m.env_id, "Pendulum-v1");
  EXPECT_EQ(m.observation_size, 3);
  EXPECT_EQ(m.action_high, std::vector<double>{2.0});
  EXPECT_EQ(m.seed, 9u);
  EXPECT_EQ(m.training_steps, 123);
  EXPECT_EQ(m.final_test_return, -150.5);
  EXPECT_EQ(m.config_toml, "preset = \"report\"\n");
}

TEST(Policy, StateDictKeysAreTheReportActors) {
  torch::manual_seed(12);
  Actor actor = test::make_actor(3, 1);
  Policy policy = Policy::load(exported("keys", actor, false, false));
  std::vector<std::string> keys;
  for (const auto& p : policy.module().named_parameters(/*recurse=*/true)) keys.push_back(p.name);
  EXPECT_EQ(keys, (std::vector<std::string>{"linear1.weight", "linear1.bias", "linear2.weight", "linear2.bias",
                                            "linear3.weight", "linear3.bias"}));
}

TEST(Policy, BadFilesGiveClearErrors) {
  const std::string dir = test::temp_dir("policy_bad");
  EXPECT_NE(error_of([&] { Policy::load(dir + "/missing.pt"); }).find("does not exist"), std::string::npos);
  EXPECT_NE(error_of([&] { Policy::load(dir); }).find("is a directory"), std::string::npos);
  {
    std::ofstream(dir + "/text.pt") << "this is not a TorchScript archive\n";
  }
  EXPECT_NE(error_of([&] { Policy::load(dir + "/text.pt"); }).find("not a readable TorchScript policy"), std::string::npos);

  torch::manual_seed(13);
  Actor actor = test::make_actor(3, 1);
  const std::string good = exported("truncate", actor, false, false);
  const auto size = std::filesystem::file_size(good);
  std::filesystem::copy_file(good, dir + "/truncated.pt");
  std::filesystem::resize_file(dir + "/truncated.pt", size / 2);
  EXPECT_NE(error_of([&] { Policy::load(dir + "/truncated.pt"); }).find("not a readable TorchScript policy"),
            std::string::npos);
  // A TorchScript file without our metadata.
  torch::jit::Module plain("__torch__.Plain");
  plain.register_attribute("training", c10::BoolType::get(), false);
  plain.define("def forward(self, x):\n    return x\n");
  plain.save(dir + "/plain.pt");
  EXPECT_NE(error_of([&] { Policy::load(dir + "/plain.pt"); }).find("no metadata.json"), std::string::npos);
}

TEST(Policy, RejectsWrongSizedAndNonFiniteObservations) {
  torch::manual_seed(14);
  Actor actor = test::make_actor(3, 1);
  Policy policy = Policy::load(exported("nan", actor, false, false));
  EXPECT_NE(error_of([&] { policy.act({1.0f, 2.0f}); }).find("observation has 2 values"), std::string::npos);
  EXPECT_NE(error_of([&] { policy.act({1.0f, std::nanf(""), 0.0f}); }).find("observation[1] is nan"), std::string::npos);
  EXPECT_NE(error_of([&] { policy.act({1.0f, 0.0f, INFINITY}); }).find("observation[2] is inf"), std::string::npos);
}

// Writes a policy plus inputs and the live actor's outputs for
// tests/policy_python_test.py (which runs this test with DDPG_FIXTURE_DIR set).
TEST(PolicyFixture, WriteForPython) {
  const char* dir = std::getenv("DDPG_FIXTURE_DIR");
  if (!dir) GTEST_SKIP() << "DDPG_FIXTURE_DIR not set";
  torch::manual_seed(15);
  Actor actor = test::make_actor(3, 1);
  export_actor(actor, ActionMap(Box{{-2.0}, {2.0}}, false, false), pendulum_metadata(false, false),
               std::string(dir) + "/actor.pt");
  const auto obs = torch::randn({1000, 3}) * 3;
  torch::NoGradGuard ng;
  const auto out = actor->forward(obs);
  std::ofstream f(std::string(dir) + "/expected.csv");
  f.precision(9);
  for (int i = 0; i < 1000; ++i)
    f << obs[i][0].item<float>() << "," << obs[i][1].item<float>() << "," << obs[i][2].item<float>() << ","
      << out[i][0].item<float>() << "\n";

  // A batch-norm actor (the paper's), its running statistics moved, and what C++ LibTorch's own
  // run of the file gives, for Python's run of the same file to match bit for bit.
  Actor bn = test::make_actor(3, 1, {32, 16}, /*batch_norm=*/true);
  bn->train();
  for (int i = 0; i < 5; ++i) bn->forward(torch::randn({64, 3}) * 2 + 0.5);
  const std::string bn_path = std::string(dir) + "/actor_bn.pt";
  export_actor(bn, ActionMap(Box{{-2.0}, {2.0}}, true, true), pendulum_metadata(true, true), bn_path);
  const auto bn_out = Policy::load(bn_path).forward(obs);
  bn->eval();
  const auto live = bn->forward(obs);
  std::ofstream g(std::string(dir) + "/expected_bn.csv");
  g.precision(17);
  for (int i = 0; i < 1000; ++i)
    g << obs[i][0].item<float>() << "," << obs[i][1].item<float>() << "," << obs[i][2].item<float>() << ","
      << bn_out[i][0].item<double>() << "," << live[i][0].item<float>() << "\n";
}

}  // namespace
}  // namespace ddpg
