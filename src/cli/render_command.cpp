// ddpg render: watch a policy (or random actions) as a GIF, MP4 or PNG frames.
#include <iostream>

#include <fmt/format.h>

#include "commands.h"
#include "ddpg/envs/registry.h"
#include "ddpg/base/errors.h"
#include "ddpg/policy/policy.h"
#include "ddpg/policy/rollout.h"
#include "ddpg/base/seeding.h"
#ifdef DDPG_HAVE_RENDER
#include "ddpg/policy/render.h"
#endif

namespace ddpg::cli {
namespace {

struct RenderArgs {
  std::string policy, env, out, state;
  bool random = false;
  int episodes = 1, width = 500, height = 500, every = 1;
  long long seed = -1;
  double fps = 30;  // Gymnasium's render_fps for both envs
};

int run_render(const RenderArgs& args) {
#ifndef DDPG_HAVE_RENDER
  (void)args;
  throw Error("this ddpg was built without rendering (needs Cairo and giflib: libcairo2-dev, libgif-dev)");
#else
  if (args.random == !args.policy.empty()) throw UsageError("give exactly one of --policy FILE and --random");
  std::unique_ptr<Policy> policy;
  if (!args.policy.empty()) policy = std::make_unique<Policy>(Policy::load(args.policy));
  const std::string id = !args.env.empty() ? args.env : policy ? policy->metadata().env_id : "Pendulum-v1";
  auto env = make_env(id);
  if (policy) policy->check_env(env->spec());
  const std::uint64_t seed = args.seed >= 0 ? static_cast<std::uint64_t>(args.seed) : policy ? policy->metadata().seed : 0;
  auto writer = make_animation_writer(args.out, args.fps / args.every);
  Rng action_rng(derive_seed(seed, 99));
  std::vector<float> observation(env->observation_size());
  const ActionFn act = [&](const float* s, double* env_action) {
    if (policy) {
      observation.assign(s, s + observation.size());
      const std::vector<double> a = policy->act(observation);
      std::copy(a.begin(), a.end(), env_action);
    } else {
      for (std::size_t i = 0; i < env->action_size(); ++i)
        env_action[i] = action_rng.uniform(env->spec().action_space.low[i], env->spec().action_space.high[i]);
    }
  };
  RolloutOptions options;
  if (!args.state.empty()) options.start_state = parse_finite_list(args.state, "--state");
  int frames = 0, episode = 0;
  options.on_step = [&](const Env& e, const std::vector<double>& action, int t, double total, bool over) {
    if (t % args.every != 0 && !over) return;  // the final state is always drawn
    const std::string a = action.empty() ? std::string("-") : fmt::format("{:+.2f}", action[0]);
    writer->add(draw_env(e, action, fmt::format("{}  ep {}  t {}  a {}  R {:.1f}", id, episode, t, a, total), args.width,
                         args.height));
    ++frames;
  };
  for (; episode < args.episodes; ++episode) {
    const EpisodeResult r = rollout(*env, test_episode_seed(seed, episode), act, options);  // eval's starts
    std::cout << fmt::format("episode {}: return {:.2f}, {} steps\n", episode, r.total_reward, r.length);
  }
  writer->finish();
  std::cout << fmt::format("wrote {} ({} frames, {}x{})\n", args.out, frames, args.width, args.height);
  return 0;
#endif
}

}  // namespace

std::vector<Command> add_render_commands(CLI::App& app) {
  auto* render = app.add_subcommand("render", "draw episodes of a policy (or random actions) as GIF, MP4 or PNG frames");
  auto a = std::make_shared<RenderArgs>();
  render->add_option("--policy", a->policy, "TorchScript policy file (a run's actor.pt)");
  render->add_flag("--random", a->random, "uniform random actions instead of a policy");
  render->add_option("--env", a->env, "environment id (default: the policy's)");
  render->add_option("--episodes", a->episodes, "episodes to draw")->check(kPositive);
  render->add_option("--seed", a->seed, "seed of the starts (default: the run's, like ddpg eval)")->check(kNonNegative);
  render->add_option("--out", a->out, "output: FILE.gif, FILE.mp4 (needs ffmpeg) or a directory of PNGs")->required();
  render->add_option("--width", a->width, "frame width in pixels")->check(CLI::Range(16, 4096));
  render->add_option("--height", a->height, "frame height in pixels")->check(CLI::Range(16, 4096));
  render->add_option("--every", a->every, "draw every K-th step")->check(kPositive);
  render->add_option("--fps", a->fps, "frames per second of the animation")->check(kPositive);
  render->add_option("--state", a->state, "start each episode from this internal state (as ddpg env replay)");
  return {{render, [a] { return run_render(*a); }}};
}

}  // namespace ddpg::cli
