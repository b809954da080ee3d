#include "ddpg/agent/batched_ddpg.h"

#include <cmath>
#include <numeric>
#include <iostream>

#include <torch/torch.h>

#include "ddpg/agent/cuda_graph.h"
#include "ddpg/agent/update_math.h"
#include "ddpg/base/errors.h"
#ifdef DDPG_HAVE_CUDA_KERNELS
#include <c10/cuda/CUDAStream.h>

#include "cuda_kernels.h"
#endif

namespace ddpg {

bool fused_kernels_built() {
#ifdef DDPG_HAVE_CUDA_KERNELS
  return true;
#else
  return false;
#endif
}

namespace {

#ifdef DDPG_HAVE_CUDA_KERNELS
cudaStream_t current_stream(const torch::Tensor& on) {
  return c10::cuda::getCurrentCUDAStream(on.device().index()).stream();
}

void check_launch(const char* what) {
  if (const std::string e = cuda_kernels::last_error(); !e.empty())
    throw std::runtime_error(std::string("the fused ") + what + " kernel did not launch: " + e);
}

// The fused kernels' form of masked_adam and of the soft update: on CUDA tensors, where asked for.
bool fused_here(bool fused, const torch::Tensor& p) { return fused && p.is_cuda(); }
#endif

}  // namespace

void masked_adam(torch::Tensor& p, const torch::Tensor& grad, torch::Tensor& exp_avg, torch::Tensor& exp_avg_sq,
                 torch::Tensor& step, const torch::Tensor& update, const torch::Tensor& agent_of,
                 const torch::Tensor& lr, const torch::optim::AdamOptions& o, bool fused) {
  torch::NoGradGuard no_grad;
  const double beta1 = std::get<0>(o.betas()), beta2 = std::get<1>(o.betas());
#ifdef DDPG_HAVE_CUDA_KERNELS
  if (fused_here(fused, p)) {
    TORCH_CHECK(p.is_contiguous() && grad.is_contiguous() && exp_avg.is_contiguous() && exp_avg_sq.is_contiguous(),
                "masked_adam: the fused kernel needs contiguous tensors");
    auto bias = torch::empty({2 * step.size(0)}, p.options());
    cuda_kernels::masked_adam(p.data_ptr<float>(), grad.data_ptr<float>(), exp_avg.data_ptr<float>(),
                              exp_avg_sq.data_ptr<float>(), step.data_ptr<double>(), update.data_ptr<bool>(),
                              agent_of.data_ptr<std::int64_t>(), lr.data_ptr<double>(), bias.data_ptr<float>(),
                              step.size(0), p.numel(), beta1, beta2, o.eps(), o.weight_decay(), current_stream(p));
    check_launch("Adam");
    return;
  }
#else
  (void)fused;
#endif
  step.add_(update.to(step.scalar_type()));
  // Each agent's step size and 1 / sqrt(1 - beta2^t), in double as torch::optim::Adam has them
  // (1 - 0.999^t in float32 loses a third of its digits early on), then per element.
  const auto step_size = (lr / (1 - torch::pow(beta1, step))).to(p.scalar_type()).index_select(0, agent_of);
  const auto correction2 = (1 / (1 - torch::pow(beta2, step)).sqrt()).to(p.scalar_type()).index_select(0, agent_of);
  const auto on = update.index_select(0, agent_of);
  const auto g = o.weight_decay() != 0 ? grad + o.weight_decay() * p : grad;
  const auto m = exp_avg * beta1 + g * (1 - beta1);
  const auto v = exp_avg_sq * beta2 + g * g * (1 - beta2);
  const auto stepped = p - step_size * m / (v.sqrt() * correction2 + o.eps());
  // where(), not a product with the flag: an agent with no steps yet divides by a zero bias correction.
  p.copy_(torch::where(on, stepped, p));
  exp_avg.copy_(torch::where(on, m, exp_avg));
  exp_avg_sq.copy_(torch::where(on, v, exp_avg_sq));
}

BatchedDDPG::BatchedDDPG(const std::vector<const AgentState*>& starts, torch::Device device, GraphOptions graphs)
    : k_(static_cast<std::int64_t>(starts.size())), device_(device) {
  if (starts.empty()) throw std::invalid_argument("a batch of agents needs at least one");
  const AgentState& first = *starts.front();
  const Config& c = first.config();
  if (const std::string why = declines(first.actor()->spec, first.critic()->spec); !why.empty())
    throw std::invalid_argument("BatchedDDPG: " + why);
  obs_ = first.observation_size();
  act_ = first.action_size();
  batch_size_ = c.batch_size;
  fused_ = c.fused_optimizer && device.is_cuda() && fused_kernels_built();
  one_call_batch_norm_ = c.fused_batch_norm && device.is_cuda();
  gamma_ = c.gamma;
  mask_terminals_ = c.mask_terminals;

  actor_ = make_net(*first.actor(), true);
  critic_ = make_net(*first.critic(), true);
  actor_target_ = make_net(*first.actor_target(), false);
  critic_target_ = make_net(*first.critic_target(), false);
  critic_.options = torch::optim::AdamOptions().weight_decay(c.critic_weight_decay);
  // What may differ per agent: the learning rates and tau, one value per agent as [K] tensors.
  std::vector<double> tau;
  for (const AgentState* s : starts) {
    actor_lr_.push_back(s->config().actor_lr);
    critic_lr_.push_back(s->config().critic_lr);
    tau.push_back(s->config().tau);
  }
  const auto per_agent = [&](const std::vector<double>& v, torch::Dtype dtype) {
    return torch::tensor(v, torch::kFloat64).to(torch::TensorOptions().dtype(dtype).device(device_));
  };
  actor_.lr = per_agent(actor_lr_, torch::kFloat64);
  critic_.lr = per_agent(critic_lr_, torch::kFloat64);
  tau_ = per_agent(tau, torch::kFloat32);

  const auto f = torch::TensorOptions().dtype(torch::kFloat32).device(device);
  const auto host = torch::TensorOptions().dtype(torch::kFloat32).pinned_memory(device.is_cuda());
  batch_ = torch::zeros({k_, batch_size_, batch_row_size()}, f);
  batch_host_ = torch::zeros({k_, batch_size_, batch_row_size()}, host);
  updating_ = torch::zeros({k_}, f.dtype(torch::kBool));
  updating_host_ = torch::zeros({k_}, host.dtype(torch::kBool));
  actor_updating_ = torch::zeros({k_}, f.dtype(torch::kBool));
  actor_updating_host_ = torch::zeros({k_}, host.dtype(torch::kBool));
  sum_critic_loss_ = torch::zeros({k_}, f);
  sum_actor_loss_ = torch::zeros({k_}, f);
  sum_q_ = torch::zeros({k_}, f);
  counts_.assign(static_cast<std::size_t>(k_), 0);
  actor_counts_.assign(static_cast<std::size_t>(k_), 0);
  for (std::int64_t k = 0; k < k_; ++k) load_agent(k, *starts[static_cast<std::size_t>(k)]);
  Config cpu = c;
  cpu.device = "cpu";
  scratch_ = blank_state(cpu, obs_, act_, torch::kCPU);
  inputs_copied_ = std::make_unique<CopyFence>(device_);
  make_calls(std::move(graphs), c.cuda_graphs);
}

// The update (whole and critic-only) and acting as GraphedCalls: CUDA graphs where the device and the
// config allow, else the work as it is.
void BatchedDDPG::make_calls(GraphOptions graphs, bool cuda_graphs) {
  if (!graphs.api) {
    const bool on = cuda_graphs;
    const torch::Device d = device_;
    graphs.api = [on, d]() { return on ? cuda_graph_api(d) : nullptr; };
  }
  if (!graphs.warn) graphs.warn = [](const std::string& m) { std::cerr << "ddpg: warning: " << m << std::endl; };
  // What each call writes, for the check of its first replay.
  const auto update_state = [this] {
    std::vector<torch::Tensor> written{actor_.flat,        actor_.exp_avg,       actor_.exp_avg_sq,   actor_.step,
                                       critic_.flat,       critic_.exp_avg,      critic_.exp_avg_sq,  critic_.step,
                                       actor_target_.flat, critic_target_.flat,  sum_critic_loss_,    sum_actor_loss_,
                                       sum_q_};
    for (const Net* net : {&actor_, &critic_, &actor_target_, &critic_target_})
      if (net->running.defined()) {  // batch norm's running statistics
        written.push_back(net->running);
        written.push_back(net->batches_tracked);
      }
    return written;
  };
  const auto warn = graphs.warn;
  update_call_ = std::make_unique<GraphedCall>([this] { update_on_device(true); }, update_state, graphs.api(),
                                               [warn](const std::string& m) { warn("the update: " + m); });
  // policy_frequency > 1: on the steps where no agent's actor steps, the actor's half of the
  // update changes nothing (its Adam step is masked off, its tau is 0), so it is left out.
  critic_call_ = std::make_unique<GraphedCall>([this] { update_on_device(false); }, update_state, graphs.api(),
                                               [warn](const std::string& m) { warn("the critic's update: " + m); });
  graphs_ = std::move(graphs);
  acting(1);  // the training steps' acting, made with the update (its capture's warnings among theirs)
}

BatchedDDPG::Acting& BatchedDDPG::acting(std::int64_t rows) {
  auto& a = acting_[rows];
  if (a) return *a;
  a = std::make_unique<Acting>();
  const auto f = torch::TensorOptions().dtype(torch::kFloat32).device(device_);
  const auto host = torch::TensorOptions().dtype(torch::kFloat32).pinned_memory(device_.is_cuda());
  a->obs_in = torch::zeros({k_, rows, obs_}, f);
  a->obs_host = torch::zeros({k_, rows, obs_}, host);
  a->actions_out = torch::zeros({k_, rows, act_}, f);
  a->actions_host = torch::zeros({k_, rows, act_}, host);
  a->observations_copied = std::make_unique<CopyFence>(device_);
  Acting* self = a.get();
  const auto warn = graphs_.warn;
  const std::string what = rows == 1 ? "acting: " : "acting on " + std::to_string(rows) + " rows: ";
  a->call = std::make_unique<GraphedCall>(
      [this, self] {
        torch::NoGradGuard no_grad;
        self->actions_out.copy_(forward(actor_, self->obs_in));
      },
      [self] { return std::vector<torch::Tensor>{self->actions_out}; }, graphs_.api(),
      [warn, what](const std::string& m) { warn(what + m); });
  return *a;
}

BatchedDDPG::~BatchedDDPG() = default;

const std::vector<std::string>& BatchedDDPG::shared_keys() {
  static const std::vector<std::string> keys = {
      "actor_hidden", "critic_hidden",       "critic_action_layer", "batch_norm",       "target_batch_norm",
      "gamma", "batch_size",   "critic_weight_decay", "mask_terminals",      "policy_frequency", "device",
      "engine", "cuda_graphs", "fused_optimizer", "fused_batch_norm", "regroup_tail", "test_actor"};
  return keys;
}

std::string BatchedDDPG::declines(const NetworkSpec&, const NetworkSpec&) { return ""; }

std::int64_t BatchedDDPG::device_bytes(const Config& c, std::int64_t obs, std::int64_t act, std::int64_t agents) {
  // Counted per agent from the shapes make_net() and update_on_device() use (4-byte floats,
  // 8-byte indices), then multiplied; BENCHMARKS.md compares it with what a GPU measured.
  const NetworkSpec actor = actor_spec(c, obs, act), critic = critic_spec(c, obs, act);
  const std::int64_t params = actor.parameter_count() + critic.parameter_count();
  // Trained networks: flat, grad, two moments (4 B each) and agent_of (8 B); targets: flat and agent_of.
  const std::int64_t state = params * (4 * 4 + 8) + params * (4 + 8);
  // Adam's and the soft update's elementwise temporaries: about 15 per parameter, 4 B each.
  const std::int64_t temporaries = params * 15 * 4;
  // The minibatch, and activations: each of the update's 5 forward passes keeps a layer's
  // pre-activation and output, and the two backward passes as much again.
  const std::int64_t n = c.batch_size;
  auto sum = [](const std::vector<std::int64_t>& v) { return std::accumulate(v.begin(), v.end(), std::int64_t{0}); };
  const std::int64_t widths = std::max(sum(actor.hidden), sum(critic.hidden)) + obs + act + 1;
  const std::int64_t activations = n * widths * 2 * 5 * 2 * 4;
  const std::int64_t minibatch = n * minibatch_row_size(obs, act) * 4;
  return agents * (state + temporaries + activations + minibatch);
}

double BatchedDDPG::flops_per_env_step(const Config& c, std::int64_t obs, std::int64_t act) {
  // A network's multiply-adds per minibatch row, in all and past its first layer.
  const auto macs = [](const NetworkSpec& spec, std::size_t from) {
    double n = 0;
    for (std::size_t l = from; l < spec.layer_count(); ++l)
      n += static_cast<double>(spec.layer_in(l)) * static_cast<double>(spec.layer_output(l));
    return n;
  };
  const NetworkSpec actor = actor_spec(c, obs, act), critic = critic_spec(c, obs, act);
  const double a = macs(actor, 0), a_inner = macs(actor, 1), q = macs(critic, 0), q_inner = macs(critic, 1);
  const double critic_step = a + q      // mu'(s') and Q'(s', mu'(s'))
                             + q        // Q(s, a)
                             + q + q_inner;  // its weights' and inner inputs' gradients
  const double actor_step = a + q       // mu(s), Q(s, mu(s))
                            + q         // Q's input gradients down to the action (all layers, as autograd does)
                            + a + a_inner;  // the actor's weights' and inner inputs' gradients
  return 2.0 * static_cast<double>(c.batch_size) * (critic_step + actor_step / c.policy_frequency);
}

bool BatchedDDPG::update_captured() const { return update_call_->captured(); }

std::string BatchedDDPG::graph_status() const {
  std::string s = "update " + update_call_->status();
  if (critic_calls_ > 0) s += "; critic-only update " + critic_call_->status();
  s += "; acting " + acting_.at(1)->call->status();
  for (const auto& [rows, a] : acting_)
    if (rows > 1) s += "; acting on " + std::to_string(rows) + " rows " + a->call->status();
  return s;
}

BatchedDDPG::Net BatchedDDPG::make_net(const NetworkImpl& module, bool trained) const {
  const NetworkSpec& spec = module.spec;
  Net net;
  net.join = spec.second_input_layer;
  net.batch_statistics = module.is_training();
  std::int64_t size = 0, running = 0;
  for (std::size_t l = 0; l < spec.layer_count(); ++l) {
    const auto out = spec.layer_output(l), in = spec.layer_in(l);
    const std::int64_t norm = spec.normalizes(l) ? spec.layer_input(l) : 0;
    net.layers.push_back({in, out, spec.activation(l), norm});
    size += k_ * (out * in + out + 2 * norm);
    running += k_ * 2 * norm;
    if (norm > 0) {
      const auto& o = module.norm.at(l)->options;
      TORCH_CHECK(o.affine() && o.track_running_stats() && o.momentum().has_value(),
                  "BatchedDDPG: batch norm without scale and shift, running statistics or a momentum");
      net.eps = o.eps();
      net.momentum = *o.momentum();
    }
  }
  const auto f = torch::TensorOptions().dtype(torch::kFloat32).device(device_);
  const auto index = torch::TensorOptions().dtype(torch::kInt64).device(device_);
  net.flat = torch::zeros({size}, f);
  if (trained) {
    net.grad = torch::zeros({size}, f);
    net.exp_avg = torch::zeros({size}, f);
    net.exp_avg_sq = torch::zeros({size}, f);
    net.step = torch::zeros({k_}, f.dtype(torch::kFloat64));
  }
  // Layer by layer, in the module's parameters() order: its weights [K, out, in], its biases [K, out],
  // and with batch norm its scale and shift [K, norm], each a contiguous block of flat: leaves whose
  // gradients are the same blocks of grad. Adam and the soft update then see one tensor per network;
  // agent_of says whose each element is.
  std::vector<torch::Tensor> owners;
  std::int64_t offset = 0;
  const auto block = [&](std::vector<std::int64_t> shape) {
    std::int64_t per_agent = 1;
    for (auto d : shape) per_agent *= d;
    std::vector<std::int64_t> batched{k_};
    batched.insert(batched.end(), shape.begin(), shape.end());
    auto p = torch::empty({0}, f);
    p.set_data(net.flat.narrow(0, offset, k_ * per_agent).view(batched));
    if (trained) {
      p.set_requires_grad(true);
      p.mutable_grad() = net.grad.narrow(0, offset, k_ * per_agent).view(batched);
    }
    net.blocks.push_back({offset, per_agent, std::move(shape)});
    owners.push_back(torch::arange(k_, index).repeat_interleave(per_agent));
    offset += k_ * per_agent;
    return p;
  };
  for (const auto& l : net.layers) {
    net.W.push_back(block({l.out, l.in}));
    net.b.push_back(block({l.out}));
    net.gamma.push_back(l.norm > 0 ? block({l.norm}) : torch::Tensor());
    net.beta.push_back(l.norm > 0 ? block({l.norm}) : torch::Tensor());
  }
  net.agent_of = torch::cat(owners);
  if (running > 0) {  // the running means and variances, layer by layer
    net.running = torch::zeros({running}, f);
    net.batches_tracked = torch::zeros({k_}, index);
    std::vector<torch::Tensor> running_owners;
    std::int64_t at = 0;
    for (const auto& l : net.layers) {
      for (auto* list : {&net.running_mean, &net.running_var}) {
        list->push_back(l.norm > 0 ? net.running.narrow(0, at, k_ * l.norm).view({k_, l.norm}) : torch::Tensor());
        if (l.norm == 0) continue;
        running_owners.push_back(torch::arange(k_, index).repeat_interleave(l.norm));
        at += k_ * l.norm;
      }
    }
    net.running_agent_of = torch::cat(running_owners);
  }
  return net;
}

torch::Tensor batch_norm_each(const torch::Tensor& x, const torch::Tensor& gamma, const torch::Tensor& beta,
                              const torch::Tensor& running_mean, const torch::Tensor& running_var,
                              const torch::Tensor& track, double momentum, double eps, bool one_call) {
  if (one_call) {
    // Agent k's feature f is column k F + f of [N, K F]: per column, batch norm is each agent's own.
    const std::int64_t k = x.size(0), n = x.size(1), f = x.size(2);
    const auto columns = x.transpose(0, 1).reshape({n, k * f});
    const auto per_agent = [&](const torch::Tensor& y) { return y.view({n, k, f}).transpose(0, 1); };
    const auto norm = [&](const torch::Tensor& mean, const torch::Tensor& var, bool training) {
      return per_agent(torch::batch_norm(columns, gamma.reshape({k * f}), beta.reshape({k * f}), mean.view({k * f}),
                                         var.view({k * f}), training, momentum, eps, /*cudnn_enabled=*/true));
    };
    if (!track.defined()) return norm(running_mean, running_var, /*training=*/false);
    // torch::batch_norm moves every column's statistics, and its backward keeps the tensors it was given:
    // it moves copies, of which the marked agents' are taken.
    torch::Tensor mean, var;
    {
      torch::NoGradGuard no_grad;
      mean = running_mean.clone();
      var = running_var.clone();
    }
    const auto y = norm(mean, var, /*training=*/true);
    torch::NoGradGuard no_grad;
    const auto on = track.unsqueeze(1);
    running_mean.copy_(torch::where(on, mean, running_mean));
    running_var.copy_(torch::where(on, var, running_var));
    return y;
  }
  const auto g = gamma.unsqueeze(1), b = beta.unsqueeze(1);
  if (!track.defined())
    return (x - running_mean.unsqueeze(1)) * (g / (running_var.unsqueeze(1) + eps).sqrt()) + b;
  const auto mean = x.mean(1, /*keepdim=*/true);
  const auto centred = x - mean;
  const auto var = centred.pow(2).mean(1, /*keepdim=*/true);  // biased, as BatchNorm1d normalizes
  {
    torch::NoGradGuard no_grad;  // the running statistics move for the agents `track` marks
    const double unbiased = static_cast<double>(x.size(1)) / static_cast<double>(x.size(1) - 1);
    const auto on = track.unsqueeze(1);
    running_mean.copy_(torch::where(on, mean.squeeze(1).detach() * momentum + running_mean * (1 - momentum), running_mean));
    running_var.copy_(
        torch::where(on, var.squeeze(1).detach() * (unbiased * momentum) + running_var * (1 - momentum), running_var));
  }
  return centred * (var + eps).rsqrt() * g + b;
}

// b + x W^T for every agent: one batched product on a GPU. On the CPU, agent by agent, each a batch of
// one, so that an agent's bits never depend on its group: LibTorch 2.x's CPU batched product rounds a
// product with one output column (the critic's last layer) differently for a batch of K than for a
// batch of one (BLAS's batched gemm against its gemm), which LibTorch 1.13's did not (README, "Determinism").
torch::Tensor BatchedDDPG::affine(const torch::Tensor& b, const torch::Tensor& x, const torch::Tensor& W) const {
  if (!device_.is_cpu() || k_ == 1) return torch::baddbmm(b.unsqueeze(1), x, W.transpose(1, 2));
  const auto bs = b.split(1), xs = x.split(1), Ws = W.split(1);
  std::vector<torch::Tensor> y;
  for (std::int64_t k = 0; k < k_; ++k) y.push_back(torch::baddbmm(bs[k].unsqueeze(1), xs[k], Ws[k].transpose(1, 2)));
  return torch::cat(y);
}

// The network on x [K, N, in] (and the second input [K, N, size] where it joins), every agent its own.
torch::Tensor BatchedDDPG::forward(const Net& net, const torch::Tensor& x, const torch::Tensor& second,
                                   const torch::Tensor& track) const {
  torch::Tensor y = x;
  for (std::size_t l = 0; l < net.layers.size(); ++l) {
    if (net.layers[l].norm > 0)  // batch norm of the state path, each agent over its own minibatch
      y = batch_norm_each(y, net.gamma[l], net.beta[l], net.running_mean[l], net.running_var[l], track, net.momentum,
                          net.eps, one_call_batch_norm_);
    if (static_cast<int>(l) == net.join) y = torch::cat({y, second}, 2);
    y = activate(affine(net.b[l], y, net.W[l]), net.layers[l].activation);
  }
  if (track.defined() && net.batches_tracked.defined()) {
    torch::NoGradGuard no_grad;
    net.batches_tracked.add_(track.to(torch::kInt64));
  }
  return y;
}

torch::Tensor BatchedDDPG::target_track(const Net& net, const torch::Tensor& updating) {
  return net.batch_statistics ? updating : torch::Tensor();
}

void BatchedDDPG::act_rows(const float* observations, float* actions, std::int64_t rows) {
  Acting& a = acting(rows);
  a.observations_copied->wait();
  std::copy_n(observations, k_ * rows * obs_, a.obs_host.data_ptr<float>());
  a.obs_in.copy_(a.obs_host, /*non_blocking=*/true);
  a.observations_copied->record();
  (*a.call)();
  a.actions_host.copy_(a.actions_out);  // waits for the device
  std::copy_n(a.actions_host.data_ptr<float>(), k_ * rows * act_, actions);
}

float* BatchedDDPG::minibatch(std::int64_t k) {
  inputs_copied_->wait();  // the last update's copy out of this memory has finished
  return batch_host_.data_ptr<float>() + k * batch_size_ * batch_row_size();
}

void BatchedDDPG::update(const std::vector<bool>& updating, const std::vector<bool>& actor_updating) {
  inputs_copied_->wait();
  auto* u = updating_host_.data_ptr<bool>();
  auto* ua = actor_updating_host_.data_ptr<bool>();
  bool any_actor = false;
  for (std::int64_t k = 0; k < k_; ++k) {
    const auto i = static_cast<std::size_t>(k);
    u[k] = updating[i];
    ua[k] = u[k] && (actor_updating.empty() || actor_updating[i]);
    counts_[i] += u[k];
    actor_counts_[i] += ua[k];
    any_actor = any_actor || ua[k];
  }
  batch_.copy_(batch_host_, /*non_blocking=*/true);
  updating_.copy_(updating_host_, /*non_blocking=*/true);
  actor_updating_.copy_(actor_updating_host_, /*non_blocking=*/true);
  inputs_copied_->record();
  if (any_actor) {
    (*update_call_)();
  } else {
    ++critic_calls_;
    (*critic_call_)();
  }
}

// DDPG::update's steps for every agent at once; agents whose updating_ is false keep their state.
// Without with_actor, the critic's step only: no agent's actor steps this time (policy_frequency).
void BatchedDDPG::update_on_device(bool with_actor) {
  const auto s = batch_.narrow(2, 0, obs_), a = batch_.narrow(2, obs_, act_), r = batch_.narrow(2, obs_ + act_, 1);
  const auto s2 = batch_.narrow(2, obs_ + act_ + 1, obs_), terminal = batch_.narrow(2, 2 * obs_ + act_ + 1, 1);
  // Set y_i = r_i + gamma Q'(s_{i+1}, mu'(s_{i+1}))
  torch::Tensor y;
  {
    torch::NoGradGuard no_grad;
    const auto next_action = forward(actor_target_, s2, {}, target_track(actor_target_, updating_));
    const auto next_q = forward(critic_target_, s2, next_action, target_track(critic_target_, updating_));
    y = td_target(r, terminal, next_q, gamma_, mask_terminals_);
  }

  // Update the critic by minimizing L = 1/N sum (y_i - Q(s_i, a_i))^2, each agent its own L
  const auto q = forward(critic_, s, a, updating_);
  const auto critic_loss = squared_error(q, y).mean({1, 2});
  critic_.grad.zero_();
  critic_loss.sum().backward();  // the sum's gradient for agent k is that of agent k's own loss
  masked_adam(critic_.flat, critic_.grad, critic_.exp_avg, critic_.exp_avg_sq, critic_.step, updating_,
              critic_.agent_of, critic_.lr, critic_.options, fused_);
  {
    torch::NoGradGuard no_grad;
    const auto zero = torch::zeros({}, critic_loss.options());
    sum_critic_loss_.add_(torch::where(updating_, critic_loss.detach(), zero));
    sum_q_.add_(torch::where(updating_, q.detach().mean({1, 2}), zero));
  }
  // Where no actor steps, its Adam step would be masked off and its tau would be 0: nothing would change.
  if (!with_actor) return;

  // Update the actor with the sampled policy gradient: minimize -mean Q(s, mu(s)) against the
  // just-updated critic. The critic's weights need no gradient here (the reference's next zero_grad discards it).
  // Both in train mode, as the reference's modules: each moves its batch norm's running statistics.
  Net critic_now = critic_;
  for (auto* list : {&critic_now.W, &critic_now.b, &critic_now.gamma, &critic_now.beta})
    for (auto& p : *list)
      if (p.defined()) p = p.detach();
  const auto q_pi = forward(critic_now, s, forward(actor_, s, {}, actor_updating_), actor_updating_);
  const auto actor_loss = -q_pi.mean({1, 2});
  actor_.grad.zero_();
  actor_loss.sum().backward();
  masked_adam(actor_.flat, actor_.grad, actor_.exp_avg, actor_.exp_avg_sq, actor_.step, actor_updating_,
              actor_.agent_of, actor_.lr, actor_.options, fused_);

  torch::NoGradGuard no_grad;
  // Update the target networks: theta' <- tau theta + (1 - tau) theta', with the actor (policy_frequency),
  // each agent with its own tau
  const auto rate = actor_updating_.to(torch::kFloat32) * tau_;
  soft_update_flat(actor_target_, actor_, rate);
  soft_update_flat(critic_target_, critic_, rate);
  for (auto [target, source] : {std::pair{&actor_target_, &actor_}, std::pair{&critic_target_, &critic_}})
    if (target->running.defined())  // and batch norm's running statistics, as soft_update() (networks.h)
      target->running.lerp_(source->running, rate.index_select(0, source->running_agent_of));
  sum_actor_loss_.add_(torch::where(actor_updating_, actor_loss.detach(), torch::zeros({}, actor_loss.options())));
}

// A target network's parameters move towards its network's by each agent's rate (its tau where its actor
// stepped, else 0): one fused kernel on CUDA, else ATen's lerp.
void BatchedDDPG::soft_update_flat(Net& target, const Net& source, const torch::Tensor& rate) const {
#ifdef DDPG_HAVE_CUDA_KERNELS
  if (fused_here(fused_, target.flat)) {
    cuda_kernels::soft_update(target.flat.data_ptr<float>(), source.flat.data_ptr<float>(),
                              actor_updating_.data_ptr<bool>(), tau_.data_ptr<float>(),
                              source.agent_of.data_ptr<std::int64_t>(), target.flat.numel(),
                              current_stream(target.flat));
    check_launch("soft update");
    return;
  }
#endif
  target.flat.lerp_(source.flat, rate.index_select(0, source.agent_of));
}

UpdateStats BatchedDDPG::take_update_stats(std::int64_t k) {
  UpdateStats s;
  auto& count = counts_[static_cast<std::size_t>(k)];
  auto& actor_count = actor_counts_[static_cast<std::size_t>(k)];
  s.updates = count;
  torch::NoGradGuard no_grad;
  if (count > 0) {
    const double n = static_cast<double>(count);
    s.critic_loss = sum_critic_loss_[k].item<double>() / n;
    s.mean_q = sum_q_[k].item<double>() / n;
  }
  if (actor_count > 0) s.actor_loss = sum_actor_loss_[k].item<double>() / static_cast<double>(actor_count);
  sum_critic_loss_[k].zero_();
  sum_actor_loss_[k].zero_();
  sum_q_[k].zero_();
  count = 0;
  actor_count = 0;
  return s;
}

void BatchedDDPG::copy_slice(const Net& net, std::int64_t k, const NetworkImpl& to) const {
  torch::NoGradGuard no_grad;
  const auto params = to.parameters();
  TORCH_CHECK(params.size() == net.blocks.size(), "BatchedDDPG: the module has other parameters than the group");
  for (std::size_t p = 0; p < params.size(); ++p) params[p].copy_(agent_block(net, net.flat, k, p));
  for (std::size_t l = 0; l < net.layers.size(); ++l) {
    if (net.layers[l].norm == 0) continue;
    const torch::nn::BatchNorm1d& bn = to.norm.at(l);
    bn->running_mean.copy_(net.running_mean[l][k]);
    bn->running_var.copy_(net.running_var[l][k]);
    bn->num_batches_tracked.copy_(net.batches_tracked[k]);
  }
}

void BatchedDDPG::load_slice(Net& net, std::int64_t k, const NetworkImpl& from) {
  torch::NoGradGuard no_grad;
  const auto params = from.parameters();
  TORCH_CHECK(params.size() == net.blocks.size(), "BatchedDDPG: the module has other parameters than the group");
  for (std::size_t p = 0; p < params.size(); ++p) agent_block(net, net.flat, k, p).copy_(params[p]);
  for (std::size_t l = 0; l < net.layers.size(); ++l) {
    if (net.layers[l].norm == 0) continue;
    const torch::nn::BatchNorm1d& bn = from.norm.at(l);
    net.running_mean[l][k].copy_(bn->running_mean);
    net.running_var[l][k].copy_(bn->running_var);
    net.batches_tracked[k].copy_(bn->num_batches_tracked);
  }
}

torch::Tensor BatchedDDPG::agent_block(const Net& net, const torch::Tensor& flat, std::int64_t k, std::size_t param) const {
  const Block& b = net.blocks.at(param);
  return flat.narrow(0, b.offset, k_ * b.per_agent).view({k_, b.per_agent})[k].view(b.shape);
}

void BatchedDDPG::copy_agent(std::int64_t k, AgentState& to) const {
  torch::NoGradGuard no_grad;
  copy_slice(actor_, k, *to.actor_);
  copy_slice(critic_, k, *to.critic_);
  copy_slice(actor_target_, k, *to.actor_target_);
  copy_slice(critic_target_, k, *to.critic_target_);
  // Adam's moments and step count.
  const auto i = static_cast<std::size_t>(k);
  for (auto [net, adam, lr] : {std::tuple{&actor_, &to.actor_adam_, actor_lr_[i]},
                               std::tuple{&critic_, &to.critic_adam_, critic_lr_[i]}}) {
    adam->step = static_cast<std::int64_t>(std::llround(net->step[k].item<double>()));
    adam->lr = lr;
    for (std::size_t p = 0; p < adam->exp_avg.size(); ++p) {
      adam->exp_avg[p].copy_(agent_block(*net, net->exp_avg, k, p));
      adam->exp_avg_sq[p].copy_(agent_block(*net, net->exp_avg_sq, k, p));
    }
  }
  UpdateSums& sums = to.sums_;
  sums.critic_loss.fill_(sum_critic_loss_[k].item<float>());
  sums.actor_loss.fill_(sum_actor_loss_[k].item<float>());
  sums.q.fill_(sum_q_[k].item<float>());
  sums.count = counts_[i];
  sums.actor_count = actor_counts_[i];
  to.changed();
}

const AgentState& BatchedDDPG::agent(std::int64_t k) {
  copy_agent(k, *scratch_);
  return *scratch_;
}

void BatchedDDPG::load_agent(std::int64_t k, const AgentState& from) {
  torch::NoGradGuard no_grad;
  load_slice(actor_, k, *from.actor());
  load_slice(critic_, k, *from.critic());
  load_slice(actor_target_, k, *from.actor_target());
  load_slice(critic_target_, k, *from.critic_target());
  for (auto [net, adam] : {std::pair{&actor_, &from.actor_adam()}, std::pair{&critic_, &from.critic_adam()}}) {
    for (std::size_t p = 0; p < adam->exp_avg.size(); ++p) {
      agent_block(*net, net->exp_avg, k, p).copy_(adam->exp_avg[p]);
      agent_block(*net, net->exp_avg_sq, k, p).copy_(adam->exp_avg_sq[p]);
    }
    net->step[k].fill_(static_cast<double>(adam->step));
  }
  const UpdateSums& sums = from.sums();
  sum_critic_loss_[k].fill_(sums.critic_loss.item<float>());
  sum_actor_loss_[k].fill_(sums.actor_loss.item<float>());
  sum_q_[k].fill_(sums.q.item<float>());
  counts_[static_cast<std::size_t>(k)] = sums.count;
  actor_counts_[static_cast<std::size_t>(k)] = sums.actor_count;
}

}  // namespace ddpg
