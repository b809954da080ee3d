// Every CPU kernel against the ATen op it stands in for: the same bits, not
// merely close. Shapes include the report's and odd ones (tails of vectors,
// blocks of the cascade sum).
#include <gtest/gtest.h>
#include <torch/torch.h>
#include <torch/version.h>

#include <cmath>
#include <cstring>

#include "ddpg/cpu_kernels.h"
#include "ddpg/ddpg.h"

namespace ddpg {
namespace {

#define REQUIRE_KERNELS() \
  if (!cpu::available()) GTEST_SKIP() << "the ATen ops run instead: " << cpu::unavailable_reason();

float* ptr(const torch::Tensor& t) { return t.data_ptr<float>(); }

// Bitwise equality, with the first differing element named.
::testing::AssertionResult same_bits(const torch::Tensor& expected, const torch::Tensor& actual) {
  const auto e = expected.contiguous(), a = actual.contiguous();
  if (e.sizes() != a.sizes()) return ::testing::AssertionFailure() << "sizes differ";
  for (std::int64_t i = 0; i < e.numel(); ++i) {
    const float x = ptr(e)[i], y = ptr(a)[i];
    if (std::memcmp(&x, &y, sizeof(float)) != 0)
      return ::testing::AssertionFailure() << "element " << i << " of " << e.numel() << ": " << x << " vs " << y;
  }
  return ::testing::AssertionSuccess();
}

class CpuKernels : public ::testing::Test {
 protected:
  void SetUp() override { torch::manual_seed(7); }
  torch::NoGradGuard no_grad;
};

TEST_F(CpuKernels, LinearLayersAsAddmmAndMm) {
  REQUIRE_KERNELS();
  for (auto [rows, in, out] : std::vector<std::array<std::int64_t, 3>>{
           {256, 4, 256}, {256, 256, 64}, {256, 64, 1}, {64, 401, 300}, {100, 3, 37}, {1, 3, 256}, {1, 64, 1}}) {
    SCOPED_TRACE(testing::Message() << rows << "x" << in << " -> " << out);
    const auto x = torch::randn({rows, in}), W = torch::randn({out, in}), b = torch::randn({out});
    auto y = torch::empty({rows, out});
    cpu::linear(ptr(x), ptr(W), ptr(b), ptr(y), rows, in, out);
    EXPECT_TRUE(same_bits(at::addmm(b, x, W.t()), y));

    const auto dy = torch::randn({rows, out});
    auto dW = torch::empty({out, in}), db = torch::empty({out}), dx = torch::empty({rows, in});
    cpu::linear_weight_grads(ptr(x), ptr(dy), ptr(dW), ptr(db), rows, in, out);
    EXPECT_TRUE(same_bits(dy.t().mm(x), dW));
    EXPECT_TRUE(same_bits(dy.sum(0), db));
    cpu::linear_input_grad(ptr(dy), ptr(W), ptr(dx), rows, in, out);
    EXPECT_TRUE(same_bits(dy.mm(W), dx));
  }
}

TEST_F(CpuKernels, SumsInAtenOrder) {
  REQUIRE_KERNELS();
  for (std::int64_t n : {1, 3, 7, 8, 15, 16, 17, 33, 64, 100, 255, 256, 1000, 17537, 70000}) {
    const auto x = torch::randn({n}) * 100;
    const float s = cpu::sum(ptr(x), n);
    EXPECT_TRUE(same_bits(x.sum(), torch::tensor(s))) << n;
    EXPECT_TRUE(same_bits(x.mean(), torch::tensor(cpu::mean(ptr(x), n)))) << n;
  }
  for (auto [rows, cols] : std::vector<std::array<std::int64_t, 2>>{
           {256, 256}, {256, 64}, {64, 400}, {100, 300}, {256, 1}, {7, 5}, {256, 3}, {256, 40}, {256, 9}, {3, 300}, {1, 256}, {1000, 2}}) {
    const auto x = torch::randn({rows, cols});
    auto out = torch::empty({cols});
    cpu::column_sums(ptr(x), rows, cols, ptr(out));
    EXPECT_TRUE(same_bits(x.sum(0), out)) << rows << "x" << cols;
  }
}

TEST_F(CpuKernels, ActivationsAndTheirGradients) {
  REQUIRE_KERNELS();
  for (std::int64_t n : {1, 3, 8, 13, 64, 256, 1000}) {
    SCOPED_TRACE(n);
    auto x = torch::randn({n}) * 3;
    x[0] = -0.0f;  // clamp_min keeps the sign of a zero
    auto r = x.clone();
    cpu::relu(ptr(r), n);
    EXPECT_TRUE(same_bits(torch::relu(x), r));
    auto t = x.clone();
    cpu::tanh(ptr(t), n);
    EXPECT_TRUE(same_bits(torch::tanh(x), t));
  }
  // Backward passes read d from a wider matrix (a narrow()ed view), as the critic's do.
  const std::int64_t rows = 100, cols = 37, wide = 40;
  const auto d_wide = torch::randn({rows, wide}), d = d_wide.narrow(1, 0, cols);
  auto h = torch::relu(torch::randn({rows, cols}));
  const auto y = torch::tanh(torch::randn({rows, cols}));
  auto out = torch::empty({rows, cols});
  cpu::relu_backward(ptr(d_wide), wide, ptr(h), ptr(out), rows, cols);
  EXPECT_TRUE(same_bits(at::threshold_backward(d, h, 0), out));
  cpu::tanh_backward(ptr(d_wide), wide, ptr(y), ptr(out), rows, cols);
  EXPECT_TRUE(same_bits(at::tanh_backward(d, y), out));

  const auto a = torch::randn({rows, 3}), b = torch::randn({rows, 2});
  auto cat = torch::empty({rows, 5});
  cpu::copy_columns(ptr(a), rows, 3, ptr(cat), 5, 0);
  cpu::copy_columns(ptr(b), rows, 2, ptr(cat), 5, 3);
  EXPECT_TRUE(same_bits(torch::cat({a, b}, 1), cat));
}

TEST_F(CpuKernels, TargetsAndLoss) {
  REQUIRE_KERNELS();
  for (std::int64_t n : {64, 100, 256}) {
    const auto r = torch::randn({n, 1}) * 8, q = torch::randn({n, 1}) * 50, q_next = torch::randn({n, 1}) * 50;
    const auto terminal = (torch::rand({n, 1}) < 0.3).to(torch::kFloat32);
    auto y = torch::empty({n, 1});
    for (bool mask : {false, true}) {
      cpu::td_target(ptr(r), ptr(terminal), ptr(q_next), ptr(y), n, 0.99, mask);
      EXPECT_TRUE(same_bits(td_target(r, terminal, q_next, 0.99, mask), y)) << n << " mask " << mask;
    }
    auto grad = torch::empty({n, 1});
    const float loss = cpu::mse_loss_and_grad(ptr(q), ptr(y), ptr(grad), n);
    EXPECT_TRUE(same_bits(torch::mse_loss(q, y), torch::tensor(loss)));
    EXPECT_TRUE(same_bits(at::mse_loss_backward(torch::ones({}), q, y, at::Reduction::Mean), grad));
  }
}

TEST_F(CpuKernels, AdamAsTorchOptimAdam) {
  REQUIRE_KERNELS();
  for (double weight_decay : {0.0, 0.01}) {
    const std::int64_t n = 17537;  // the report actor's parameter count: a vector tail of 1
    auto p_ref = torch::randn({n}), p = p_ref.clone();
    torch::optim::Adam adam({p_ref}, torch::optim::AdamOptions(1e-3).weight_decay(weight_decay));
    auto m = torch::zeros({n}), v = torch::zeros({n});
    for (std::int64_t step = 1; step <= 5; ++step) {
      const auto g = torch::randn({n}) * (step == 3 ? 1e-20 : 1.0);  // one step of tiny gradients
      p_ref.mutable_grad() = g.clone();
      adam.step();
      cpu::adam(ptr(p), ptr(g), ptr(m), ptr(v), n, {1e-3, 0.9, 0.999, 1e-8, weight_decay, step});
      const auto& state = static_cast<torch::optim::AdamParamState&>(*adam.state().begin()->second);
      ASSERT_TRUE(same_bits(p_ref, p)) << "step " << step << " weight decay " << weight_decay;
      ASSERT_TRUE(same_bits(state.exp_avg(), m));
      ASSERT_TRUE(same_bits(state.exp_avg_sq(), v));
    }
  }
}

TEST_F(CpuKernels, SoftUpdateAsMulAndAdd) {
  REQUIRE_KERNELS();
  const std::int64_t n = 17793;
  auto target = torch::randn({n}), source = torch::randn({n});
  auto expected = target.clone();
  expected.mul_(1.0 - 0.001).add_(source, 0.001);
  cpu::soft_update(ptr(target), ptr(source), n, 0.001);
  EXPECT_TRUE(same_bits(expected, target));
}

TEST_F(CpuKernels, OneObservationLayerWhereExact) {
  REQUIRE_KERNELS();
  for (auto [in, out] : std::vector<std::array<std::int64_t, 2>>{{3, 256}, {256, 64}, {64, 1}, {400, 300}, {13, 21}}) {
    SCOPED_TRACE(testing::Message() << in << " -> " << out);
    const auto W = torch::randn({out, in}), b = torch::randn({out});
    auto WT = torch::empty({in, out});
    cpu::transpose(ptr(W), ptr(WT), out, in);
    EXPECT_TRUE(same_bits(W.t().contiguous(), WT));
    if (!cpu::linear_one_exact(in, out)) continue;  // acting then uses cpu::linear for this layer
    for (int i = 0; i < 50; ++i) {
      const auto x = torch::randn({1, in}) * 2;
      auto y = torch::empty({out});
      cpu::linear_one(ptr(x), ptr(WT), ptr(b), ptr(y), in, out, /*relu=*/true);
      ASSERT_TRUE(same_bits(torch::relu(at::addmm(b, x, W.t())).view({-1}), y));
    }
  }
}

// The check turns the kernels off where they would change the bits, so a
// broken kernel would only show as a skip: on the LibTorch this project is
// built and measured with (Debian's 1.13 with its OpenBLAS, x86-64), they must run.
TEST(CpuKernelsCheck, RunOnDebiansLibTorch) {
#if TORCH_VERSION_MAJOR == 1 && defined(__x86_64__)
  if (!__builtin_cpu_supports("avx2") || !__builtin_cpu_supports("fma")) GTEST_SKIP() << "no AVX2 + FMA";
  EXPECT_TRUE(cpu::available()) << cpu::unavailable_reason();
#else
  GTEST_SKIP() << "LibTorch " << TORCH_VERSION << ": the kernels run only where they match its ops (" 
               << (cpu::available() ? "they do" : cpu::unavailable_reason()) << ")";
#endif
}

TEST(CpuKernelsCheck, AvailableMeansTheCheckPassed) {
  if (!cpu::available()) GTEST_SKIP() << cpu::unavailable_reason();
  EXPECT_EQ("", cpu::matches_aten());
  EXPECT_EQ("", cpu::unavailable_reason());
}

// A whole agent: the same updates with the kernels and with the ATen ops.
void expect_same_training(Config c, std::int64_t obs, std::int64_t act) {
  auto run = [&](bool kernels) {
    cpu::set_enabled(kernels);
    torch::manual_seed(11);
    auto agent = std::make_unique<DDPG>(c, obs, act, torch::kCPU);
    ReplayBuffer replay(500, obs, act);
    Rng rng(3);
    std::vector<float> s(obs), a(act), mu(act);
    for (int i = 0; i < 500; ++i) {
      for (auto& x : s) x = static_cast<float>(rng.uniform(-2, 2));
      for (auto& x : a) x = static_cast<float>(rng.uniform(-1, 1));
      replay.add(s.data(), a.data(), rng.uniform(-10, 0), s.data(), rng.uniform(0, 1) < 0.05);
    }
    std::vector<float> actions;
    for (int i = 0; i < 30; ++i) {
      agent->update(replay.sample(c.batch_size, rng));
      agent->act(s.data(), mu.data());
      actions.insert(actions.end(), mu.begin(), mu.end());
    }
    cpu::set_enabled(true);
    return std::make_pair(std::move(agent), actions);
  };
  const auto [ref, ref_actions] = run(false);
  const auto [fast, fast_actions] = run(true);
  auto flat = [](const torch::nn::Module& m) {
    std::vector<torch::Tensor> ps;
    for (const auto& p : m.parameters()) ps.push_back(p.reshape({-1}));
    return torch::cat(ps);
  };
  EXPECT_TRUE(same_bits(flat(*ref->actor), flat(*fast->actor)));
  EXPECT_TRUE(same_bits(flat(*ref->critic), flat(*fast->critic)));
  EXPECT_TRUE(same_bits(flat(*ref->actor_target), flat(*fast->actor_target)));
  EXPECT_TRUE(same_bits(flat(*ref->critic_target), flat(*fast->critic_target)));
  EXPECT_TRUE(same_bits(ref->update_stats_state().to(torch::kFloat32), fast->update_stats_state().to(torch::kFloat32)));
  EXPECT_EQ(0, std::memcmp(ref_actions.data(), fast_actions.data(), sizeof(float) * ref_actions.size()));
}

TEST(CpuKernelsTraining, ReportPresetSameBitsAsAten) {
  REQUIRE_KERNELS();
  expect_same_training(report_preset(), 3, 1);
}

TEST(CpuKernelsTraining, PaperPresetWithMaskingAndDecaySameBitsAsAten) {
  REQUIRE_KERNELS();
  Config c = paper_preset();
  c.batch_size = 100;  // not a multiple of the vector width
  expect_same_training(c, 2, 1);
}

TEST(CpuKernelsActing, FollowsInPlaceChangesToTheActor) {
  REQUIRE_KERNELS();
  torch::NoGradGuard no_grad;
  torch::manual_seed(5);
  DDPG agent(report_preset(), 3, 1, torch::kCPU);
  const float obs[3] = {0.5f, -0.3f, 2.0f};
  float before = 0, after = 0;
  agent.act(obs, &before);
  agent.actor->linear2->weight.mul_(-1.5);  // behind the agent's back
  agent.act(obs, &after);
  const float expected = agent.actor->forward(torch::from_blob(const_cast<float*>(obs), {1, 3})).item<float>();
  EXPECT_NE(before, after);
  EXPECT_EQ(0, std::memcmp(&expected, &after, sizeof(float)));
}

}  // namespace
}  // namespace ddpg
