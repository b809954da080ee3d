// ddpg render: watch a policy (or random actions) as a GIF, MP4 or PNG frames.
#include <iostream>

#include <fmt/format.h>

#include "commands.h"
#include "ddpg/envs/registry.h"
#include "ddpg/errors.h"
#include "ddpg/policy.h"
#include "ddpg/trainer.h"
#ifdef DDPG_HAVE_RENDER
#include "ddpg/render.h"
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
  int frames = 0;
  for (int episode = 0; episode < args.episodes; ++episode) {
    std::vector<float> obs = env->reset(test_episode_seed(seed, episode));  // eval's starts
    if (!args.state.empty()) {
      env->set_state(parse_finite_list(args.state, "--state"));
      obs.assign(env->observation_size(), 0.0f);
      env->observe(obs.data());
    }
    double total = 0;
    std::vector<double> action;
    auto draw = [&](int t) {
      const std::string a = action.empty() ? std::string("-") : fmt::format("{:+.2f}", action[0]);
      writer->add(draw_env(*env, action, fmt::format("{}  ep {}  t {}  a {}  R {:.1f}", id, episode, t, a, total),
                           args.width, args.height));
      ++frames;
    };
    for (int t = 0;; ++t) {
      if (t % args.every == 0) draw(t);
      if (policy) {
        action = policy->act(obs);
      } else {
        action.resize(env->action_size());
        for (std::size_t i = 0; i < action.size(); ++i)
          action[i] = action_rng.uniform(env->spec().action_space.low[i], env->spec().action_space.high[i]);
      }
      const auto step = env->step(action);
      obs = step.observation;
      total += step.reward;
      if (step.terminated || step.truncated) {
        draw(t + 1);  // the final state, always
        std::cout << fmt::format("episode {}: return {:.2f}, {} steps\n", episode, total, t + 1);
        break;
      }
    }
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
