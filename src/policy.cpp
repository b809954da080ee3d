#include "ddpg/policy.h"

#include <cmath>
#include <filesystem>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "ddpg/build_info.h"
#include "ddpg/config.h"
#include "ddpg/errors.h"
#include "ddpg/run_files.h"

namespace ddpg {

NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE(PolicyMetadata, format_version, env_id, observation_size, action_size, action_low,
                                   action_high, scale_actions, clip_actions, preset, config_toml, seed, training_steps,
                                   training_episodes, final_test_return, torch_version, parameters_fnv1a64)

namespace {

std::string float_list(const std::vector<double>& v) {
  std::string s = "[";
  for (std::size_t i = 0; i < v.size(); ++i) s += fmt::format("{}{:.9g}", i ? ", " : "", v[i]);
  return s + "]";
}

// A child module like nn.Linear: weight [out, in], bias [out].
torch::jit::Module linear_module(const torch::nn::Linear& layer, const std::shared_ptr<torch::jit::CompilationUnit>& cu) {
  torch::jit::Module m("__torch__.ddpg.Linear", cu, /*shouldMangle=*/true);
  m.register_attribute("training", c10::BoolType::get(), false);
  m.register_parameter("weight", layer->weight.detach().to(torch::kCPU).clone(), false);
  m.register_parameter("bias", layer->bias.detach().to(torch::kCPU).clone(), false);
  m.define(R"(
def forward(self, x):
    return torch.addmm(self.bias, x, self.weight.t())
)");
  return m;
}

// forward(): the actor, then the same clip and scale as ActionMap. Children are
// called as .forward(): Module::define compiles `self` as a plain class, which
// has no __call__.
std::string policy_source(const ActionMap& actions) {
  std::vector<double> lo, hi, env_lo, half_range;
  for (std::size_t i = 0; i < actions.size(); ++i) {
    lo.push_back(actions.actor_low(i));
    hi.push_back(actions.actor_high(i));
    env_lo.push_back(actions.env_low()[i]);
    half_range.push_back(0.5 * (actions.env_high()[i] - actions.env_low()[i]));
  }
  std::string s = R"(
def forward(self, obs):
    x = obs
    one = obs.dim() == 1
    if one:
        x = obs.unsqueeze(0)
    y = torch.relu(self.linear1.forward(x))
    y = torch.relu(self.linear2.forward(y))
    y = torch.tanh(self.linear3.forward(y))
)";
  if (actions.clips()) {
    s += fmt::format("    y = torch.max(torch.min(y, torch.tensor({}, dtype=y.dtype, device=y.device)), "
                     "torch.tensor({}, dtype=y.dtype, device=y.device))\n",
                     float_list(hi), float_list(lo));
  }
  if (actions.scales()) {
    s += fmt::format("    y = (y + 1.0) * torch.tensor({}, dtype=y.dtype, device=y.device) + "
                     "torch.tensor({}, dtype=y.dtype, device=y.device)\n",
                     float_list(half_range), float_list(env_lo));
  }
  s += R"(    if one:
        y = y.squeeze(0)
    return y
)";
  return s;
}

// FNV-1a 64 over the float32 bytes of the parameters, in order.
template <typename Tensors>
std::string parameters_checksum(const Tensors& tensors) {
  Fnv1a64 h;
  for (const torch::Tensor& t : tensors) {
    const auto c = t.detach().to(torch::kCPU, torch::kFloat32).contiguous();
    h.add(c.data_ptr(), static_cast<std::size_t>(c.numel()) * sizeof(float));
  }
  return h.hex();
}

}  // namespace

std::string PolicyMetadata::to_json() const { return nlohmann::json(*this).dump(2); }

PolicyMetadata PolicyMetadata::from_json(const std::string& text, const std::string& source) {
  try {
    const auto j = nlohmann::json::parse(text);
    const int version = j.at("format_version").get<int>();
    if (version != kFormatVersion)
      throw Error(fmt::format("{}: policy format version {} is not supported (this build reads {})", source, version,
                              kFormatVersion));
    return j.get<PolicyMetadata>();
  } catch (const nlohmann::json::exception& e) {
    throw Error(source + ": invalid policy metadata: " + e.what());
  }
}

PolicyMetadata policy_metadata(const Config& config, const EnvSpec& env, std::int64_t training_steps,
                               int training_episodes, double final_test_return) {
  PolicyMetadata m;
  m.env_id = config.env;
  m.observation_size = static_cast<std::int64_t>(env.observation_space.size());
  m.action_size = static_cast<std::int64_t>(env.action_space.size());
  m.action_low = env.action_space.low;
  m.action_high = env.action_space.high;
  m.scale_actions = config.scale_actions;
  m.clip_actions = config.clip_actions;
  m.preset = config.preset;
  m.config_toml = to_toml(config);
  m.seed = config.seed;
  m.training_steps = training_steps;
  m.training_episodes = training_episodes;
  m.final_test_return = final_test_return;
  m.torch_version = build_info().torch_version;
  return m;
}

void export_actor(const Actor& actor, const ActionMap& actions, const PolicyMetadata& metadata, const std::string& path) {
  auto cu = std::make_shared<torch::jit::CompilationUnit>();
  torch::jit::Module policy("__torch__.ddpg.Policy", cu, /*shouldMangle=*/true);
  policy.register_attribute("training", c10::BoolType::get(), false);
  policy.register_module("linear1", linear_module(actor->linear1, cu));
  policy.register_module("linear2", linear_module(actor->linear2, cu));
  policy.register_module("linear3", linear_module(actor->linear3, cu));
  policy.define(policy_source(actions));
  PolicyMetadata meta = metadata;
  meta.parameters_fnv1a64 = parameters_checksum(actor->parameters());
  torch::jit::ExtraFilesMap extra{{"metadata.json", meta.to_json()}};
  std::ostringstream bytes;
  try {
    policy.save(bytes, extra);  // in memory first: the file is written whole or not at all
  } catch (const c10::Error& e) {
    throw Error("cannot write policy '" + path + "': " + e.what_without_backtrace());
  }
  write_file_atomically(path, bytes.str());
}

Policy::Policy(std::string path, torch::jit::Module module, PolicyMetadata metadata, torch::Device device)
    : path_(std::move(path)), module_(std::move(module)), metadata_(std::move(metadata)), device_(device) {}

void Policy::check_env(const EnvSpec& env) const {
  if (static_cast<std::int64_t>(env.observation_space.size()) != metadata_.observation_size)
    throw Error(fmt::format("policy '{}' takes {} observation values but {} gives {}", path_,
                            metadata_.observation_size, env.id, env.observation_space.size()));
  if (static_cast<std::int64_t>(env.action_space.size()) != metadata_.action_size)
    throw Error(fmt::format("policy '{}' outputs {} action values but {} takes {}", path_, metadata_.action_size,
                            env.id, env.action_space.size()));
}

Policy Policy::load(const std::string& path, torch::Device device) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw Error("policy file '" + path + "' does not exist");
  if (std::filesystem::is_directory(path, ec)) throw Error("policy path '" + path + "' is a directory, not a file");
  torch::jit::ExtraFilesMap extra{{"metadata.json", ""}};
  torch::jit::Module module;
  try {
    module = torch::jit::load(path, device, extra);
  } catch (const c10::Error& e) {
    std::string why = e.what_without_backtrace();
    why = why.substr(0, why.find('\n'));
    throw Error("'" + path + "' is not a readable TorchScript policy (corrupt, truncated or another format): " + why);
  } catch (const std::exception& e) {
    throw Error("'" + path + "' is not a readable TorchScript policy: " + e.what());
  }
  if (extra["metadata.json"].empty()) throw Error("'" + path + "' has no metadata.json: not a ddpg policy");
  module.eval();
  PolicyMetadata metadata = PolicyMetadata::from_json(extra["metadata.json"], path);
  std::vector<torch::Tensor> parameters;
  for (const auto& p : module.parameters(/*recurse=*/true)) parameters.push_back(p);
  if (parameters_checksum(parameters) != metadata.parameters_fnv1a64)
    throw Error("'" + path + "' is corrupt: its weights do not match the checksum in its metadata");
  return Policy(path, std::move(module), std::move(metadata), device);
}

torch::Tensor Policy::forward(const torch::Tensor& observations) {
  torch::NoGradGuard no_grad;
  return module_.forward({observations.to(device_, torch::kFloat32)}).toTensor();
}

std::vector<double> Policy::act(const std::vector<float>& observation) {
  if (static_cast<std::int64_t>(observation.size()) != metadata_.observation_size)
    throw Error(fmt::format("observation has {} values, the policy ({}) takes {}", observation.size(),
                            metadata_.env_id, metadata_.observation_size));
  for (std::size_t i = 0; i < observation.size(); ++i)
    if (!std::isfinite(observation[i]))
      throw Error(fmt::format("observation[{}] is {}, not a finite number", i, observation[i]));
  const auto obs = torch::from_blob(const_cast<float*>(observation.data()),
                                    {static_cast<std::int64_t>(observation.size())}, torch::kFloat32);
  const auto y = forward(obs).to(torch::kCPU, torch::kFloat64).contiguous();
  return std::vector<double>(y.data_ptr<double>(), y.data_ptr<double>() + y.numel());
}

}  // namespace ddpg
