#pragma once
// A trained actor outside the training program: a TorchScript file that
// torch.jit.load (Python) and torch::jit::load (C++) both read.
//
// forward(obs) takes float32 [batch, obs] or [obs] and returns the
// deterministic action in the environment's units, exactly as the trained
// agent sends it (scaling and clipping as the run's config does them).
// Children linear1..3 hold weight and bias, so state_dict() loads straight
// into the report's Python Actor class. metadata.json travels inside.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <torch/script.h>

#include "ddpg/policy/action_map.h"
#include "ddpg/agent/networks.h"

namespace ddpg {

struct PolicyMetadata {
  static constexpr int kFormatVersion = 1;
  int format_version = kFormatVersion;
  std::string env_id;
  std::int64_t observation_size = 0;
  std::int64_t action_size = 0;
  std::vector<double> action_low, action_high;
  bool scale_actions = false;
  bool clip_actions = false;
  std::string preset;
  std::string config_toml;  // the run's full effective config
  std::uint64_t seed = 0;
  std::int64_t training_steps = 0;
  int training_episodes = 0;
  double final_test_return = 0;
  std::string torch_version;  // of the exporting build
  std::string parameters_fnv1a64;  // checksum of the weights' bytes: catches a corrupted file

  std::string to_json() const;
  static PolicyMetadata from_json(const std::string& text, const std::string& source);
};

struct Config;
struct EnvSpec;
// The metadata of a run's policy: env, bounds and action handling from the config.
PolicyMetadata policy_metadata(const Config& config, const EnvSpec& env, std::int64_t training_steps,
                               int training_episodes, double final_test_return);

// The actor as TorchScript, with metadata.json as an extra file: the bytes, and the file.
std::string policy_bytes(const Actor& actor, const ActionMap& actions, const PolicyMetadata& metadata);
void export_actor(const Actor& actor, const ActionMap& actions, const PolicyMetadata& metadata,
                  const std::string& path);

class Policy {
 public:
  // Throws ddpg::Error naming the problem: missing file, not a TorchScript
  // archive, truncated or corrupt, no metadata.
  static Policy load(const std::string& path, torch::Device device = torch::kCPU);
  // What export_actor() would write for this actor, loaded back from memory: the trainer's test
  // episodes act through it, so that `ddpg eval` of actor.pt repeats them bit for bit.
  static Policy of_actor(const Actor& actor, const ActionMap& actions, const PolicyMetadata& metadata);

  // The action for one observation, in env units. Throws ddpg::Error on a
  // wrong size or a non-finite value.
  std::vector<double> act(const std::vector<float>& observation);
  void act(const float* observation, double* action);  // observation_size values in, action_size out
  // Batched: [batch, obs] or [obs] float32.
  torch::Tensor forward(const torch::Tensor& observations);

  // Throws ddpg::Error when env's observation or action size is not the policy's.
  void check_env(const EnvSpec& env) const;

  const PolicyMetadata& metadata() const { return metadata_; }
  torch::jit::Module& module() { return module_; }

 private:
  Policy(std::string path, torch::jit::Module module, PolicyMetadata metadata, torch::Device device);
  // Loads through `load` (a file or in-memory bytes), then checks the metadata and the weights' checksum.
  static Policy from_source(const std::function<torch::jit::Module(torch::jit::ExtraFilesMap&)>& load,
                            const std::string& path, torch::Device device);
  std::string path_;
  torch::jit::Module module_;
  PolicyMetadata metadata_;
  torch::Device device_;
};

}  // namespace ddpg
