// The CPU engine against the reference (LibTorch ops, autograd, torch::optim::Adam).
//
// The two compute the same math in float32 with different summation orders, so
// they agree up to rounding, not bit for bit. The budgets, and why:
// - A layer's forward pass, given the same inputs: each output is a sum of
//   in + 1 products, and any float32 evaluation order of such a sum is within
//   gamma_k = k u / (1 - k u) (u = 2^-24) of the exact value times the sum of
//   the terms' magnitudes (Higham, Accuracy and Stability, sec. 3.1); two such
//   evaluations are within twice that. Through a network the bound propagates:
//   an input error e becomes |W| e, ReLU and tanh are 1-Lipschitz, tanh itself
//   rounds to within a few ulps. The gradients of a layer likewise.
// - A whole network's gradients, and Adam: measured against the same
//   computation in float64 (exact, to float32's eyes), the engine's error must
//   be at most 4 times the reference's own float32 error, plus 8 u of the
//   value's size. Both are float32 evaluations of one formula, so their errors
//   are of one order.
// - Whole agents: see same_training() below.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <functional>
#include <limits>
#include <map>
#include <sstream>

#include "ddpg/agent/cpu_engine.h"
#include "ddpg/agent/reference_update.h"
#include "agents.h"

namespace ddpg {
namespace {

constexpr double kU = 0x1.0p-24;  // float32 unit roundoff
double gamma_k(double k) { return k * kU / (1 - k * kU); }

float* ptr(const torch::Tensor& t) { return t.data_ptr<float>(); }
torch::Tensor f64(const torch::Tensor& t) { return t.detach().to(torch::kFloat64); }

// Every element of `actual` within `bound` (same shape) of `expected`.
::testing::AssertionResult within(const torch::Tensor& actual, const torch::Tensor& expected, const torch::Tensor& bound) {
  const auto diff = (f64(actual) - f64(expected)).abs();
  const auto over = diff > f64(bound);
  if (!over.any().item<bool>()) return ::testing::AssertionSuccess();
  const auto i = (diff - f64(bound)).argmax().item<std::int64_t>();
  return ::testing::AssertionFailure() << over.sum().item<std::int64_t>() << " of " << diff.numel()
                                       << " elements outside the rounding budget; worst: element " << i << " differs by "
                                       << diff.reshape(-1)[i].item<double>() << ", budget "
                                       << f64(bound).reshape(-1)[i].item<double>();
}

// The engine's error against the float64 value is at most 4 times the reference's plus 8 u of its size (top comment).
::testing::AssertionResult as_accurate(const torch::Tensor& engine, const torch::Tensor& reference, const torch::Tensor& exact) {
  const double e_engine = (f64(engine) - exact).norm().item<double>();
  const double e_reference = (f64(reference) - exact).norm().item<double>();
  const double budget = 4 * e_reference + 8 * kU * exact.norm().item<double>();
  if (e_engine <= budget) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "engine error " << e_engine << " > budget " << budget
                                       << " (the reference's own float32 error is " << e_reference << ")";
}

// Forward budget of one layer y = act(x W^T + b) given input error bound e_in (top comment).
torch::Tensor layer_budget(const torch::Tensor& x, const torch::Tensor& W, const torch::Tensor& b, const torch::Tensor& e_in,
                           const torch::Tensor& y, Activation a) {
  const auto Wa = f64(W).abs();
  auto e = e_in.mm(Wa.t()) + 2 * gamma_k(static_cast<double>(W.size(1) + 1)) * ((f64(x).abs() + e_in).mm(Wa.t()) + f64(b).abs());
  if (a == Activation::kTanh) e = e + 4 * kU * f64(y).abs();
  return e;
}

cpu::Mlp::Tape run_forward(cpu::Mlp& net, const torch::Tensor& x, const torch::Tensor& second) {
  cpu::Mlp::Tape tape;
  net.forward(ptr(x), second.defined() ? ptr(second) : nullptr, x.size(0), tape);
  return tape;
}

torch::Tensor output_of(const cpu::Mlp::Tape& tape, std::int64_t rows, std::int64_t cols) {
  return torch::from_blob(const_cast<float*>(tape.out()), {rows, cols}, torch::kFloat32).clone();
}

class CpuEngine : public ::testing::Test {
 protected:
  void SetUp() override { torch::manual_seed(7); }
};

TEST_F(CpuEngine, RunsOnThisBuildAndSaysWhyNotWhenItDoesNot) {
  const UpdateChoice engine = choose_update(Config{}, torch::kCPU);
  EXPECT_EQ(engine.path, UpdatePath::kCpuEngine) << "the CPU engine must run on this build: " << engine.why << " ("
                                                 << cpu_engine_build_description() << ")";
  Config reference;
  reference.engine = "reference";
  const UpdateChoice ref = choose_update(reference, torch::kCPU);
  EXPECT_EQ(ref.path, UpdatePath::kReference);
  EXPECT_NE(ref.why.find("engine = \"reference\""), std::string::npos) << ref.why;
}

TEST_F(CpuEngine, OneLayerForwardWithinTheRoundingBudget) {
  torch::NoGradGuard no_grad;
  for (auto [rows, in, out] : std::vector<std::array<std::int64_t, 3>>{
           {256, 4, 256}, {256, 256, 64}, {256, 64, 1}, {64, 401, 300}, {100, 3, 37}, {1, 3, 256}}) {
    for (auto act : {Activation::kNone, Activation::kRelu, Activation::kTanh}) {
      SCOPED_TRACE(testing::Message() << rows << "x" << in << " -> " << out << " activation " << static_cast<int>(act));
      NetworkSpec spec;  // one layer: no hidden ones
      spec.input_size = in;
      spec.output_size = out;
      spec.output_activation = act;
      const NetworkImpl layer(spec);
      const torch::nn::Linear& linear = layer.linear[0];
      cpu::Mlp net(layer, false);
      const auto x = torch::randn({rows, in});
      const auto y = output_of(run_forward(net, x, {}), rows, out);
      // Against the layer in float64 (all but exact): once on the GPU host's LibTorch 2.11, under a loaded
      // suite, this case's tanh layer was 5e-5 from LibTorch's own float32 layer in 6% of its elements and
      // within budget alone four times after; which of the two was off, this form says next time.
      const auto affine_act = [&](const torch::Tensor& xs, const torch::Tensor& w, const torch::Tensor& b) {
        auto z = at::addmm(b, xs, w.t());
        if (act == Activation::kRelu) z = z.relu();
        if (act == Activation::kTanh) z = z.tanh();
        return z;
      };
      const auto exact = affine_act(f64(x), f64(linear->weight), f64(linear->bias));
      const auto budget = layer_budget(x, linear->weight, linear->bias, torch::zeros({rows, in}, torch::kFloat64), exact, act);
      EXPECT_TRUE(within(y, exact, budget)) << "the engine's layer";
      EXPECT_TRUE(within(affine_act(x, linear->weight, linear->bias), exact, budget)) << "LibTorch's float32 layer";
    }
  }
}

TEST_F(CpuEngine, OneLayerBackwardWithinTheRoundingBudget) {
  torch::NoGradGuard no_grad;
  for (auto [rows, in, out] : std::vector<std::array<std::int64_t, 3>>{{256, 4, 256}, {256, 256, 64}, {64, 401, 300}, {100, 3, 37}}) {
    SCOPED_TRACE(testing::Message() << rows << "x" << in << " -> " << out);
    NetworkSpec spec;  // one layer whose input is concat(x, a)
    spec.input_size = in - 1;
    spec.second_input_size = 1;
    spec.second_input_layer = 0;
    spec.output_size = out;
    const NetworkImpl layer(spec);
    const torch::nn::Linear& linear = layer.linear[0];
    cpu::Mlp net(layer, true);
    const auto x = torch::randn({rows, in - 1}), a = torch::randn({rows, 1}), dy = torch::randn({rows, out});
    const auto tape = run_forward(net, x, a);
    cpu::Mlp::Scratch scratch;
    auto d_a = torch::empty({rows, 1});
    net.backward(tape, ptr(dy), rows, /*weight_grads=*/true, ptr(d_a), scratch);
    const auto xa = torch::cat({x, a}, 1);
    const auto dW = torch::from_blob(net.layers[0].dW.data(), {out, in}).clone();
    const auto db = torch::from_blob(net.layers[0].db.data(), {out}).clone();
    // dW = dy^T x: sums over the rows; db: column sums; dx = dy W: sums over the outputs.
    EXPECT_TRUE(within(dW, dy.t().mm(xa), 2 * gamma_k(static_cast<double>(rows)) * f64(dy).abs().t().mm(f64(xa).abs())));
    EXPECT_TRUE(within(db, dy.sum(0), 2 * gamma_k(static_cast<double>(rows)) * f64(dy).abs().sum(0)));
    const auto dx = dy.mm(linear->weight);
    EXPECT_TRUE(within(d_a, dx.narrow(1, in - 1, 1),
                       (2 * gamma_k(static_cast<double>(out)) * f64(dy).abs().mm(f64(linear->weight).abs())).narrow(1, in - 1, 1)));
  }
}

// The networks as the engine computes them from their specs, against their forward():
// the propagated forward budget, and gradients as accurate as autograd's own.
TEST_F(CpuEngine, NetworksMatchTheirForwardAndAutograd) {
  const std::int64_t rows = 64, obs = 3, act = 2;
  Actor actor = test::make_actor(obs, act, {256, 64});
  Critic critic1 = test::make_critic(obs, act, {256, 64}, 1), critic2 = test::make_critic(obs, act, {400, 300}, 2, 3e-3);
  Critic critic3 = test::make_critic(obs, act, {64, 32, 16}, 3);  // three hidden layers, the action at the third
  const auto s = torch::randn({rows, obs}), a = torch::rand({rows, act}) * 2 - 1;

  // The actor: forward budget layer by layer, on the reference's activations.
  {
    cpu::Mlp net(*actor, true);
    const auto tape = run_forward(net, s, {});
    torch::NoGradGuard no_grad;
    auto x = s;
    auto e = torch::zeros({rows, obs}, torch::kFloat64);
    for (std::size_t l = 0; l < actor->linear.size(); ++l) {
      const torch::nn::Linear& linear = actor->linear[l];
      const Activation a = actor->spec.activation(l);
      auto y = at::addmm(linear->bias, x, linear->weight.t());
      y = a == Activation::kRelu ? y.relu() : y.tanh();
      e = layer_budget(x, linear->weight, linear->bias, e, y, a);
      x = y;
    }
    EXPECT_TRUE(within(output_of(tape, rows, act), actor->forward(s), e));
  }
  // Gradients of every network against autograd, in float32 and in float64.
  auto check_gradients = [&](NetworkImpl& module,
                             const std::function<torch::Tensor(const torch::Tensor&, const torch::Tensor&)>& forward,
                             const torch::Tensor& second) {
    const std::int64_t second_size = module.spec.second_input_layer >= 0 ? module.spec.second_input_size : 0;
    cpu::Mlp net(module, true);
    const auto tape = run_forward(net, s, second);
    const std::int64_t out = module.spec.output_size;
    const auto d_out = torch::randn({rows, out});
    cpu::Mlp::Scratch scratch;
    auto d_second = torch::zeros({rows, std::max<std::int64_t>(second_size, 1)});
    net.backward(tape, ptr(d_out), rows, true, second_size ? ptr(d_second) : nullptr, scratch);

    auto autograd = [&](torch::ScalarType type) {
      module.to(type);
      for (auto& p : module.parameters()) p.mutable_grad() = torch::Tensor();
      auto sec = second.defined() ? second.to(type).clone().requires_grad_(true) : torch::Tensor();
      const auto y = forward(s.to(type), sec);
      (y * d_out.to(type)).sum().backward();
      std::vector<torch::Tensor> grads;
      for (const auto& p : module.parameters()) grads.push_back(p.grad().clone());
      if (sec.defined()) grads.push_back(sec.grad().clone());
      module.to(torch::kFloat32);
      return grads;
    };
    const auto exact = autograd(torch::kFloat64);
    const auto reference = autograd(torch::kFloat32);
    std::size_t i = 0;
    for (auto& l : net.layers) {
      SCOPED_TRACE(testing::Message() << "layer " << i / 2);
      EXPECT_TRUE(as_accurate(torch::from_blob(l.dW.data(), {l.out, l.in}), reference[i], exact[i]));
      EXPECT_TRUE(as_accurate(torch::from_blob(l.db.data(), {l.out}), reference[i + 1], exact[i + 1]));
      i += 2;
    }
    if (second_size) EXPECT_TRUE(as_accurate(d_second, reference[i], exact[i])) << "d(second input)";
    // And the output against float64 too (a different check from the budget above: all networks).
    torch::NoGradGuard no_grad;
    const auto y32 = forward(s, second);
    module.to(torch::kFloat64);
    const auto y64 = forward(s.to(torch::kFloat64), second.defined() ? second.to(torch::kFloat64) : torch::Tensor());
    module.to(torch::kFloat32);
    EXPECT_TRUE(as_accurate(output_of(tape, rows, out), y32, y64)) << "forward";
  };
  check_gradients(*actor, [&](const torch::Tensor& x, const torch::Tensor&) { return actor->forward(x); }, {});
  for (Critic* c : {&critic1, &critic2, &critic3}) {
    SCOPED_TRACE(testing::Message() << "critic, action at layer " << (*c)->spec.second_input_layer + 1);
    check_gradients(**c, [&](const torch::Tensor& x, const torch::Tensor& u) { return (*c)->forward(x, u); }, a);
  }
}

TEST_F(CpuEngine, AdamAndSoftUpdateMatchLibTorch) {
  for (double weight_decay : {0.0, 1e-2}) {
    SCOPED_TRACE(testing::Message() << "weight decay " << weight_decay);
    const auto start = torch::randn({1000});
    const torch::optim::AdamOptions options = torch::optim::AdamOptions(1e-3).weight_decay(weight_decay);
    auto run_libtorch = [&](torch::ScalarType type) {
      auto p = start.to(type).clone().requires_grad_(true);
      torch::optim::Adam adam({p}, options);
      for (int step = 1; step <= 20; ++step) {
        torch::manual_seed(step);
        p.mutable_grad() = torch::randn({1000}).to(type) * 1e-2;
        adam.step();
      }
      return p.detach();
    };
    auto p = start.clone(), m = torch::zeros({1000}), v = torch::zeros({1000});
    for (int step = 1; step <= 20; ++step) {
      torch::manual_seed(step);
      const auto g = torch::randn({1000}) * 1e-2;
      cpu::adam(ptr(p), ptr(g), ptr(m), ptr(v), 1000, options, step);
    }
    EXPECT_TRUE(as_accurate(p - start, run_libtorch(torch::kFloat32) - start, f64(run_libtorch(torch::kFloat64)) - f64(start)));
  }
  const auto target = torch::randn({777}), source = torch::randn({777});
  auto ours = target.clone();
  cpu::soft_update(ptr(ours), ptr(source), 777, 0.01f);
  // Each element is one multiply-add pair: within 2 ulps either way.
  EXPECT_TRUE(within(ours, target * 0.99 + source * 0.01, 4 * kU * (f64(target).abs() + f64(source).abs() * 0.01)));
}

// ---- whole agents --------------------------------------------------------------

std::vector<Batch> random_batches(int count, int n, int obs, int act) {
  std::vector<Batch> out;
  torch::manual_seed(99);
  for (int i = 0; i < count; ++i)
    out.push_back({torch::randn({n, obs}), torch::rand({n, act}) * 2 - 1, -torch::rand({n, 1}) * 10,
                   torch::randn({n, obs}), (torch::rand({n, 1}) < 0.1).to(torch::kFloat32)});
  return out;
}

// Engine and reference trained side by side from the same start on the same batches.
struct SideBySide {
  std::vector<torch::Tensor> start, engine, reference;  // per network, flattened
  std::vector<UpdateStats> engine_stats, reference_stats;  // per update
};

// engine_config: the engine's agent of another config; change_engine: a change to the engine's agent
// before the engine is built on it (its modules' options, say).
SideBySide train_side_by_side(Config c, int obs, int act, int updates, const Config* engine_config = nullptr,
                              const std::function<void(AgentState&)>& change_engine = {}) {
  const Config e = engine_config ? *engine_config : c;
  torch::manual_seed(3);
  AgentState engine_state(e, obs, act, torch::kCPU);
  torch::manual_seed(3);
  AgentState reference_state(c, obs, act, torch::kCPU);
  if (change_engine) change_engine(engine_state);
  EXPECT_EQ(ddpg::CpuEngine::declines(engine_state.actor()->spec, engine_state.critic()->spec, torch::kCPU), "");
  ddpg::CpuEngine engine(engine_state);
  ReferenceUpdate reference(reference_state);
  SideBySide out;
  out.start = test::nets(reference_state);
  for (const auto& b : random_batches(updates, c.batch_size, obs, act)) {
    const bool actor = (out.engine_stats.size() % static_cast<std::size_t>(c.policy_frequency)) == 0;
    engine.update(b, actor);
    reference.update(b, actor);
    out.engine_stats.push_back(engine.take_update_stats(0));
    out.reference_stats.push_back(reference.take_update_stats(0));
  }
  out.engine = test::nets(engine_state);
  out.reference = test::nets(reference_state);
  return out;
}

const char* const kNetNames[] = {"actor", "critic", "actor target", "critic target"};

// Whole agents diverge faster than rounding alone: where a pre-activation lies
// within rounding of 0, a ReLU takes the other side in one agent, and Adam
// turns the changed gradient of that unit into a full-sized step, most of all
// for gradients near its eps; the two agents then drift apart (after 100
// updates as far as with a 1% different learning rate). So whole agents are
// compared over 10 updates and held to what training sees:
// - each network within 0.25% of how far training moved it, plus the rounding
//   of the in-place updates themselves (about 3 roundings of u |theta| per
//   element per update in each agent: 6 N u |theta|, which is what the slowly
//   moving targets need). Measured here: at most 0.053% (the paper preset's
//   actor); a critic learning rate 1% off gives 1.0-4.3%, an actor learning
//   rate 1% off 2.3-2.8% on the actors, tau 1% off 0.96% on the targets.
// - every update's losses and mean Q within 1e-4 of 1 + |value| (batch means,
//   which rounding moves by ~1e-6; seen: 8e-6).
constexpr int kUpdates = 10;

::testing::AssertionResult same_training(const SideBySide& r, std::size_t net) {
  const double apart = (r.engine[net] - r.reference[net]).norm().item<double>();
  const double moved = (r.reference[net] - r.start[net]).norm().item<double>();
  const double budget = 2.5e-3 * moved + 6 * kUpdates * kU * r.reference[net].norm().item<double>();
  if (apart <= budget) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << kNetNames[net] << ": engine and reference " << apart << " apart, budget "
                                       << budget << " (" << apart / moved * 100 << "% of the " << moved
                                       << " training moved it)";
}

void expect_same_training(const SideBySide& r) {
  for (std::size_t i = 0; i < 4; ++i) EXPECT_TRUE(same_training(r, i));
  for (std::size_t u = 0; u < r.engine_stats.size(); ++u) {
    SCOPED_TRACE(testing::Message() << "update " << u);
    const UpdateStats &e = r.engine_stats[u], &ref = r.reference_stats[u];
    EXPECT_EQ(e.updates, 1);
    EXPECT_NEAR(e.critic_loss, ref.critic_loss, 1e-4 * (1 + std::abs(ref.critic_loss)));
    EXPECT_NEAR(e.actor_loss, ref.actor_loss, 1e-4 * (1 + std::abs(ref.actor_loss)));  // 0 on critic-only updates
    EXPECT_NEAR(e.mean_q, ref.mean_q, 1e-4 * (1 + std::abs(ref.mean_q)));
  }
}

TEST_F(CpuEngine, WholeAgentReportPresetTrainsLikeTheReference) {
  expect_same_training(train_side_by_side(Config{}, 3, 1, kUpdates));
}

TEST_F(CpuEngine, WholeAgentPaperPresetTrainsLikeTheReference) {
  // Action at the critic's second layer, masking, weight decay, 400-300 nets, two actions, batch 100
  // (without batch normalization, which the engine declines: CpuEngine.DeclinesBatchNorm).
  Config c = paper_preset();
  c.batch_norm = false;
  c.batch_size = 100;
  expect_same_training(train_side_by_side(c, 3, 2, kUpdates));
}

// Any number of hidden layers, the action joining the critic at any of them: one hidden layer, and three.
TEST_F(CpuEngine, WholeAgentOfOtherDepthsTrainsLikeTheReference) {
  Config shallow;
  shallow.actor_hidden = {64};
  shallow.critic_hidden = {64};
  expect_same_training(train_side_by_side(shallow, 3, 1, kUpdates));
  Config deep;
  deep.actor_hidden = {64, 32, 16};
  deep.critic_hidden = {48, 24, 12};
  deep.critic_action_layer = 3;
  expect_same_training(train_side_by_side(deep, 3, 2, kUpdates));
}

// The paper's batch normalization, in both of the targets' modes, and with the action joining at the
// critic's first layer (after its batch norm) as well as at its second; each network's running
// statistics and batch counts are part of what is compared (test::nets). The delayed actor too.
TEST_F(CpuEngine, WholeAgentWithBatchNormTrainsLikeTheReference) {
  const Config bn = paper_preset();
  EXPECT_EQ(ddpg::CpuEngine::declines(actor_spec(bn, 3, 1), critic_spec(bn, 3, 1), torch::kCPU), "");
  EXPECT_EQ(choose_update(bn, torch::kCPU).path, UpdatePath::kCpuEngine);
  for (const char* targets : {"running", "batch"})
    for (const int action_layer : {2, 1}) {
      SCOPED_TRACE(testing::Message() << "target_batch_norm " << targets << ", action at layer " << action_layer);
      Config c = paper_preset();
      c.batch_size = 100;
      c.target_batch_norm = targets;
      c.critic_action_layer = action_layer;
      expect_same_training(train_side_by_side(c, 3, 2, kUpdates));
    }
}

TEST_F(CpuEngine, ComputesTheDelayedActor) {
  Config delayed;
  delayed.policy_frequency = 2;
  expect_same_training(train_side_by_side(delayed, 3, 1, kUpdates));
  Config bn = paper_preset();
  bn.policy_frequency = 2;
  expect_same_training(train_side_by_side(bn, 3, 2, kUpdates));
}

// Batch norm's parts each matter to the whole-agent check: a momentum or an eps other than the
// reference's, or running statistics that do not move, fail it.
TEST_F(CpuEngine, WholeAgentBudgetCatchesABatchNormDifference) {
  Config c = paper_preset();
  c.batch_size = 100;
  const auto trained = [&](const std::function<void(AgentState&)>& change) {
    return train_side_by_side(c, 3, 2, kUpdates, nullptr, change);
  };
  const auto each_norm = [](AgentState& s, const std::function<void(torch::nn::BatchNorm1dImpl&)>& f) {
    for (NetworkImpl* net : {static_cast<NetworkImpl*>(s.actor().ptr().get()),
                             static_cast<NetworkImpl*>(s.critic().ptr().get())})
      for (const auto& bn : net->norm)
        if (bn) f(*bn.ptr());
  };
  const auto unchanged = trained([](AgentState&) {});
  for (std::size_t i = 0; i < 4; ++i) EXPECT_TRUE(same_training(unchanged, i));
  const auto momentum = trained([&](AgentState& s) { each_norm(s, [](auto& bn) { bn.options.momentum(0.11); }); });
  EXPECT_FALSE(same_training(momentum, 1)) << "momentum";
  const auto eps = trained([&](AgentState& s) { each_norm(s, [](auto& bn) { bn.options.eps(1e-1); }); });
  EXPECT_FALSE(same_training(eps, 0)) << "eps";
  const auto frozen = trained([&](AgentState& s) { each_norm(s, [](auto& bn) { bn.options.momentum(0.0); }); });
  EXPECT_FALSE(same_training(frozen, 0)) << "running statistics that do not move";
}

// The whole-agent budget sees real differences: a learning rate or tau 1% off fails it.
TEST_F(CpuEngine, WholeAgentBudgetCatchesARealDifference) {
  const Config c;
  Config critic_lr = c, actor_lr = c, tau = c;
  critic_lr.critic_lr *= 1.01;
  actor_lr.actor_lr *= 1.01;
  tau.tau *= 1.01;
  EXPECT_FALSE(same_training(train_side_by_side(c, 3, 1, kUpdates, &critic_lr), 1)) << "critic";
  EXPECT_FALSE(same_training(train_side_by_side(c, 3, 1, kUpdates, &actor_lr), 0)) << "actor";
  EXPECT_FALSE(same_training(train_side_by_side(c, 3, 1, kUpdates, &tau), 2)) << "actor target";
}

TEST_F(CpuEngine, ActingMatchesTheActorWithinTheBudget) {
  torch::manual_seed(6);
  Config c;
  AgentState agent(c, 3, 1, torch::kCPU);
  ddpg::CpuEngine engine(agent);
  AgentState other(c, 3, 1, torch::kCPU);  // other weights
  torch::NoGradGuard no_grad;
  for (int i = 0; i < 20; ++i) {
    if (i == 10) agent.assign(other);  // from outside the engine: it must act with the new weights
    const auto obs = torch::randn({1, 3}) * 3;
    float a = 0;
    engine.act(ptr(obs), &a);
    auto x = obs;
    auto e = torch::zeros({1, 3}, torch::kFloat64);
    for (std::size_t l = 0; l < agent.actor()->linear.size(); ++l) {
      const torch::nn::Linear& linear = agent.actor()->linear[l];
      const Activation act = agent.actor()->spec.activation(l);
      auto y = at::addmm(linear->bias, x, linear->weight.t());
      y = act == Activation::kRelu ? y.relu() : y.tanh();
      e = layer_budget(x, linear->weight, linear->bias, e, y, act);
      x = y;
    }
    EXPECT_TRUE(within(torch::tensor({{a}}), agent.actor().ptr()->forward(obs), e));
  }
}

// Acting with batch norm normalizes with the running statistics (the actor in eval mode), after
// updates have moved them, as the reference acts.
TEST_F(CpuEngine, ActingWithBatchNormUsesTheRunningStatistics) {
  Config c = paper_preset();
  c.batch_size = 64;
  torch::manual_seed(6);
  AgentState agent(c, 3, 2, torch::kCPU);
  ddpg::CpuEngine engine(agent);
  for (const auto& b : random_batches(3, c.batch_size, 3, 2)) engine.update(b);
  ReferenceUpdate reference(agent);
  for (int i = 0; i < 10; ++i) {
    const auto obs = torch::randn({1, 3}) * 3;
    float ours[2], theirs[2];
    engine.act(ptr(obs), ours);
    reference.act(ptr(obs), theirs);
    for (int j = 0; j < 2; ++j) EXPECT_NEAR(ours[j], theirs[j], 1e-5 * (1 + std::abs(theirs[j]))) << "row " << i;
  }
  // And not with the minibatch's: an actor that forgot eval mode acts otherwise.
  const auto obs = torch::randn({1, 3});
  float ours[2];
  engine.act(ptr(obs), ours);
  torch::NoGradGuard no_grad;
  const auto train_mode = agent.actor().ptr()->forward(torch::cat({obs, obs + 1}, 0));  // batch statistics of two rows
  EXPECT_GT(std::abs(train_mode[0][0].item<float>() - ours[0]), 1e-4);
}

TEST_F(CpuEngine, EachPathIsBitwiseDeterministic) {
  for (const bool engine : {true, false}) {
    Config c;
    std::vector<torch::Tensor> finals;
    for (int run = 0; run < 2; ++run) {
      torch::manual_seed(5);
      AgentState agent(c, 3, 1, torch::kCPU);
      ddpg::CpuEngine fast(agent);
      ReferenceUpdate reference(agent);
      for (const auto& b : random_batches(5, c.batch_size, 3, 1)) engine ? fast.update(b) : reference.update(b);
      finals.push_back(torch::cat({test::flat(*agent.actor()), test::flat(*agent.critic()), test::flat(*agent.critic_target())}));
    }
    EXPECT_TRUE(torch::equal(finals[0], finals[1])) << (engine ? "engine" : "reference");
  }
}

// A checkpoint from either path loads into either, and each trains the loaded state (the engine reads
// the state's memory, which a load copies into; the reference's Adam takes the loaded step counts).
TEST_F(CpuEngine, StateMovesBetweenPathsAndEachTrainsWhatWasLoaded) {
  Config c;
  torch::manual_seed(8);
  AgentState source(c, 3, 1, torch::kCPU);
  const auto batches = random_batches(2, c.batch_size, 3, 1);
  ddpg::CpuEngine(source).update(batches[0]);
  torch::serialize::OutputArchive out;
  source.save_state(out);
  std::ostringstream bytes;
  out.save_to(bytes);
  const auto saved = test::flat(*source.critic());
  std::map<std::string, torch::Tensor> after;
  for (const bool engine : {true, false}) {
    SCOPED_TRACE(engine ? "engine" : "reference");
    torch::manual_seed(9);
    AgentState loaded(c, 3, 1, torch::kCPU);
    std::unique_ptr<Update> path = engine ? std::unique_ptr<Update>(std::make_unique<ddpg::CpuEngine>(loaded))
                                          : std::make_unique<ReferenceUpdate>(loaded);
    std::istringstream in_bytes(bytes.str());
    torch::serialize::InputArchive in;
    in.load_from(in_bytes);
    loaded.load_state(in);
    EXPECT_TRUE(torch::equal(test::flat(*loaded.critic()), saved));
    EXPECT_EQ(loaded.critic_adam().step, 1);
    test::put_rows(batches[1], path->minibatch(0));
    path->update({true});
    EXPECT_EQ(loaded.critic_adam().step, 2);
    after[engine ? "engine" : "reference"] = test::flat(*loaded.critic());
    EXPECT_FALSE(torch::equal(after[engine ? "engine" : "reference"], saved)) << "the update did not move the loaded parameters";
  }
  // Both continued the same training: their second steps agree far better than a step's size.
  EXPECT_LT((after["engine"] - after["reference"]).norm().item<double>(), 0.05 * (after["reference"] - saved).norm().item<double>());
}

}  // namespace
}  // namespace ddpg
