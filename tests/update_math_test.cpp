// update_math.h's conformance table: each formula of the update, computed as every path computes it
// (the CPU engine's float loops, the reference's and the batched agent's tensor ops), against the
// same formula in float64. Where two paths evaluate one text in the same IEEE operations they must
// agree to the bit; elsewhere each must be within a few float32 roundings of the float64 value.
// Whole networks and agents: cpu_engine_test.cpp and batched_ddpg_test.cpp.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <functional>
#include <string>
#include <vector>

#include "ddpg/agent/batched_ddpg.h"
#include "ddpg/agent/cpu_engine.h"
#include "ddpg/agent/update_math.h"

namespace ddpg {
namespace {

constexpr double kU = 0x1.0p-24;  // float32 unit roundoff
constexpr int kN = 4096;

torch::Tensor f64(const torch::Tensor& t) { return t.detach().to(torch::kFloat64); }

// Every element within `ulps` float32 roundings of the float64 value, each rounding of the size of the
// formula's terms (`terms`: the sum of their magnitudes; by default the value's own), as a sum of
// terms evaluated in float32 is (Higham, Accuracy and Stability, sec. 3.1).
::testing::AssertionResult near_exact(const torch::Tensor& value, const torch::Tensor& exact, double ulps,
                                      torch::Tensor terms = {}) {
  if (!terms.defined()) terms = exact.abs();
  const auto bound = ulps * kU * terms + 1e-37;
  const auto err = (f64(value) - exact).abs();
  if ((err <= bound).all().item<bool>()) return ::testing::AssertionSuccess();
  const auto i = (err / bound).argmax().item<std::int64_t>();
  return ::testing::AssertionFailure() << "element " << i << ": " << f64(value).reshape(-1)[i].item<double>()
                                       << " against " << exact.reshape(-1)[i].item<double>() << " (" << ulps
                                       << " roundings allowed)";
}

// networks.h's soft_update(), on modules holding these values.
struct Holder : torch::nn::Module {
  explicit Holder(const torch::Tensor& t) { p = register_parameter("p", t.clone(), /*requires_grad=*/false); }
  torch::Tensor p;
};
torch::Tensor module_soft_update(const torch::Tensor& target, const torch::Tensor& source, double tau) {
  Holder t(target), s(source);
  soft_update(t, s, tau);
  return t.p.detach();
}

// One formula's row: the engine's float form element by element, the tensor form (reference and
// batched agent), the float64 value, and whether the two float32 forms must agree to the bit.
struct Row {
  std::string formula;
  std::function<float(float, float, float)> engine;
  std::function<torch::Tensor(const torch::Tensor&, const torch::Tensor&, const torch::Tensor&)> tensor;
  std::function<torch::Tensor(const torch::Tensor&, const torch::Tensor&, const torch::Tensor&)> exact;
  bool bitwise;
  double ulps;
  // The magnitudes of the formula's terms (float64), which its roundings scale with.
  std::function<torch::Tensor(const torch::Tensor&, const torch::Tensor&, const torch::Tensor&)> terms;
};

TEST(UpdateMath, EveryPathComputesEachFormula) {
  const float gamma = 0.95f, tau = 0.01f, keep = 1.0f - tau, inv_n = 1.0f / 256;
  const double g64 = static_cast<double>(gamma), tau64 = static_cast<double>(tau);
  const std::vector<Row> table = {
      // (r, Q', terminal)
      {"td_target, the report's (never masks)", [&](float r, float q, float t) { return td_target(r, t, q, gamma, false); },
       [&](auto& r, auto& q, auto& t) { return td_target(r, t, q, static_cast<double>(gamma), false); },
       [&](auto& r, auto& q, auto&) { return r + g64 * q; }, true, 2,
       [&](auto& r, auto& q, auto&) { return r.abs() + g64 * q.abs(); }},
      {"td_target, masked", [&](float r, float q, float t) { return td_target(r, t, q, gamma, true); },
       [&](auto& r, auto& q, auto& t) { return td_target(r, t, q, static_cast<double>(gamma), true); },
       [&](auto& r, auto& q, auto& t) { return r + g64 * (1.0 - t) * q; }, true, 3,
       [&](auto& r, auto& q, auto& t) { return r.abs() + g64 * (1.0 - t) * q.abs(); }},
      {"squared error", [](float q, float y, float) { return squared_error(q, y); },
       [](auto& q, auto& y, auto&) { return squared_error(q, y); },
       [](auto& q, auto& y, auto&) { return (q - y) * (q - y); }, true, 3, nullptr},
      {"relu", [](float z, float, float) { return relu(z); }, [](auto& z, auto&, auto&) { return activate(z, Activation::kRelu); },
       [](auto& z, auto&, auto&) { return z.clamp_min(0.0); }, true, 0, nullptr},
      {"tanh", [](float z, float, float) { return std::tanh(z); },
       [](auto& z, auto&, auto&) { return activate(z, Activation::kTanh); }, [](auto& z, auto&, auto&) { return z.tanh(); },
       false, 4, nullptr},
      {"soft update (the engine's against networks.h's)",
       [&](float t, float s, float) { return ddpg::soft_update(t, s, keep, tau); },
       [&](auto& t, auto& s, auto&) { return module_soft_update(t, s, tau); },
       [&](auto& t, auto& s, auto&) { return (1.0 - tau64) * t + tau64 * s; }, false, 4,
       [&](auto& t, auto& s, auto&) { return t.abs() + tau64 * s.abs(); }},
      {"soft update (the batched agent's lerp)", [&](float t, float s, float) { return ddpg::soft_update(t, s, keep, tau); },
       [&](auto& t, auto& s, auto&) { return t.lerp(s, tau); },
       [&](auto& t, auto& s, auto&) { return (1.0 - tau64) * t + tau64 * s; }, false, 4,
       // lerp: t + tau (s - t), whose roundings scale with |t| + tau (|s| + |t|)
       [&](auto& t, auto& s, auto&) { return t.abs() + tau64 * (s.abs() + t.abs()); }},
  };
  torch::manual_seed(3);
  const auto a = torch::randn({kN}) * 10, b = torch::randn({kN}) * 10, c = (torch::rand({kN}) < 0.3).to(torch::kFloat32);
  for (const Row& row : table) {
    SCOPED_TRACE(row.formula);
    auto engine = torch::empty({kN});
    for (int i = 0; i < kN; ++i)
      engine[i] = row.engine(a[i].item<float>(), b[i].item<float>(), c[i].item<float>());
    const auto tensor = row.tensor(a, b, c);
    const auto exact = row.exact(f64(a), f64(b), f64(c));
    const auto terms = row.terms ? row.terms(f64(a), f64(b), f64(c)) : torch::Tensor();
    if (row.bitwise) EXPECT_TRUE(torch::equal(engine, tensor)) << "the float and tensor forms must agree to the bit";
    EXPECT_TRUE(near_exact(engine, exact, row.ulps, terms)) << "the engine's form";
    EXPECT_TRUE(near_exact(tensor, exact, row.ulps, terms)) << "the tensor form";
  }
}

// The derivatives the engine writes out against autograd's of the tensor forms (the reference's
// backward pass): relu and tanh from their outputs, the critic loss from Q and y.
TEST(UpdateMath, TheEnginesDerivativesAreAutogradsOfTheTensorForms) {
  torch::manual_seed(4);
  const auto z = (torch::randn({kN}) * 3).requires_grad_(true), d = torch::randn({kN});
  for (const Activation a : {Activation::kRelu, Activation::kTanh}) {
    SCOPED_TRACE(a == Activation::kRelu ? "relu" : "tanh");
    const auto h = activate(z, a);
    const auto autograd = torch::autograd::grad({h}, {z}, {d})[0];
    auto engine = torch::empty({kN});
    for (int i = 0; i < kN; ++i) {
      const float hi = h[i].item<float>(), di = d[i].item<float>();
      engine[i] = a == Activation::kRelu ? relu_grad(di, hi) : tanh_grad(di, hi);
    }
    if (a == Activation::kRelu) EXPECT_TRUE(torch::equal(engine, autograd));
    else EXPECT_TRUE(near_exact(engine, f64(d) * (1 - f64(h) * f64(h)), 4, f64(d).abs() * (1 + f64(h) * f64(h))));
  }
  // The critic loss: MSE over a minibatch of 256, torch::mse_loss (the reference's) and its gradient.
  const auto q = torch::randn({256, 1}).requires_grad_(true), y = torch::randn({256, 1});
  const auto loss = torch::mse_loss(q, y);
  const auto dq = torch::autograd::grad({loss}, {q})[0];
  float sum = 0;
  auto engine = torch::empty({256, 1});
  for (int i = 0; i < 256; ++i) {
    sum += squared_error(q[i][0].item<float>(), y[i][0].item<float>());
    engine[i][0] = squared_error_grad(q[i][0].item<float>(), y[i][0].item<float>(), 1.0f / 256);
  }
  EXPECT_TRUE(near_exact(torch::tensor(sum / 256), ((f64(q) - f64(y)).pow(2)).mean(), 256));
  EXPECT_TRUE(near_exact(loss, ((f64(q) - f64(y)).pow(2)).mean(), 16));
  EXPECT_TRUE(torch::equal(engine, dq)) << "2 (q - y) / N, a power-of-two N: exact scalings both ways";
}

// Adam in its three arithmetics (torch::optim::Adam, the engine's loop, the batched agent's masked
// tensors) from one start on the same gradients: each within a few roundings of float64 Adam.
TEST(UpdateMath, AdamInEveryArithmetic) {
  const torch::optim::AdamOptions o = torch::optim::AdamOptions(1e-3).weight_decay(1e-2);
  torch::manual_seed(5);
  const auto start = torch::randn({500});
  std::vector<torch::Tensor> grads;
  for (int i = 0; i < 20; ++i) grads.push_back(torch::randn({500}) * 1e-2);
  auto run_torch = [&](torch::ScalarType type) {
    auto p = start.to(type).clone().requires_grad_(true);
    torch::optim::Adam adam({p}, o);
    for (const auto& g : grads) {
      p.mutable_grad() = g.to(type).clone();
      adam.step();
    }
    return p.detach();
  };
  const auto exact = f64(run_torch(torch::kFloat64)) - f64(start);
  auto p = start.clone(), m = torch::zeros({500}), v = torch::zeros({500});
  for (std::size_t i = 0; i < grads.size(); ++i)
    cpu::adam(p.data_ptr<float>(), grads[i].data_ptr<float>(), m.data_ptr<float>(), v.data_ptr<float>(), 500, o,
              static_cast<std::int64_t>(i + 1));
  auto q = start.clone(), mq = torch::zeros({500}), vq = torch::zeros({500});
  auto step = torch::zeros({1}, torch::kFloat64);
  for (const auto& g : grads)
    masked_adam(q, g, mq, vq, step, torch::ones({1}, torch::kBool), torch::zeros({500}, torch::kInt64),
                torch::full({1}, 1e-3, torch::kFloat64), o);
  // The moves are ~lr per step; each arithmetic's error against float64 within a few percent of a
  // float32 evaluation's own (as cpu_engine_test.cpp's budget), here bounded absolutely.
  const double scale = exact.abs().max().item<double>();
  for (auto [name, moved] : {std::pair{"torch::optim::Adam", run_torch(torch::kFloat32) - start},
                             std::pair{"the engine", p - start}, std::pair{"the batched agent", q - start}}) {
    SCOPED_TRACE(name);
    EXPECT_LE((f64(moved) - exact).abs().max().item<double>(), 1e-4 * scale);
  }
}

}  // namespace
}  // namespace ddpg
