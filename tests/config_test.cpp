#include <functional>

#include <gtest/gtest.h>

#include "ddpg/base/config.h"
#include "ddpg/base/errors.h"
#include "test_util.h"

namespace ddpg {
namespace {

std::string error_of(const std::function<void()>& f) { return test::error_of<UsageError>(f); }

TEST(Config, ReportPresetIsTheReferenceCode) {
  const Config c = report_preset();
  EXPECT_EQ(c.gamma, 0.95);
  EXPECT_EQ(c.tau, 0.01);
  EXPECT_EQ(c.batch_size, 256);
  EXPECT_EQ(c.buffer_size, 10000);
  EXPECT_EQ(c.actor_lr, 1e-3);
  EXPECT_EQ(c.critic_lr, 1e-3);
  EXPECT_EQ(c.warmup_episodes, 2);
  EXPECT_EQ(c.eps_start, 0.9);
  EXPECT_EQ(c.eps_decay, 0.95);
  EXPECT_EQ(c.eps_min, 0.05);
  EXPECT_EQ(c.ou_theta, 0.15);
  EXPECT_EQ(c.ou_sigma, 0.2);
  EXPECT_EQ(c.ou_dt, 1.0);
  EXPECT_EQ(c.ou_reset, "never");
  EXPECT_EQ(c.gauss_sigma, 0.2);
  EXPECT_FALSE(c.scale_actions);
  EXPECT_FALSE(c.clip_actions);
  EXPECT_FALSE(c.mask_terminals);
  EXPECT_EQ(c.actor_hidden, (std::vector<std::int64_t>{256, 64}));
  EXPECT_EQ(c.critic_action_layer, 1);
  EXPECT_EQ(c.seed, 1024u);
  EXPECT_EQ(c.test_episodes, 10);
}

TEST(Config, PaperPreset) {
  const Config c = paper_preset();
  EXPECT_EQ(c.actor_hidden, (std::vector<std::int64_t>{400, 300}));
  EXPECT_EQ(c.critic_action_layer, 2);
  EXPECT_EQ(c.actor_lr, 1e-4);
  EXPECT_EQ(c.critic_weight_decay, 1e-2);
  EXPECT_EQ(c.gamma, 0.99);
  EXPECT_EQ(c.tau, 0.001);
  EXPECT_EQ(c.batch_size, 64);
  EXPECT_EQ(c.buffer_size, 1000000);
  EXPECT_EQ(c.final_layer_init, 3e-3);
  EXPECT_TRUE(c.batch_norm);
  EXPECT_EQ(c.target_batch_norm, "running");
}

TEST(Config, CleanRLPreset) {
  // CleanRL's ddpg_continuous_action.py (vwxyzjn/cleanrl at fe8d8a03), Args and the loop.
  const Config c = preset("cleanrl");
  EXPECT_EQ(c.total_timesteps, 1000000);
  EXPECT_EQ(c.warmup_steps, 25000);
  EXPECT_EQ(c.warmup_episodes, 0);
  EXPECT_EQ(c.actor_hidden, (std::vector<std::int64_t>{256, 256}));
  EXPECT_EQ(c.critic_hidden, (std::vector<std::int64_t>{256, 256}));
  EXPECT_EQ(c.critic_action_layer, 1);
  EXPECT_EQ(c.actor_lr, 3e-4);
  EXPECT_EQ(c.critic_lr, 3e-4);
  EXPECT_EQ(c.batch_size, 256);
  EXPECT_EQ(c.buffer_size, 1000000);
  EXPECT_EQ(c.gamma, 0.99);
  EXPECT_EQ(c.tau, 0.005);
  EXPECT_EQ(c.noise, "gauss");
  EXPECT_EQ(c.gauss_sigma, 0.1);
  EXPECT_EQ(c.eps_start, 1.0);
  EXPECT_EQ(c.eps_decay, 1.0);
  EXPECT_EQ(c.policy_frequency, 2);
  EXPECT_TRUE(c.mask_terminals && c.scale_actions && c.clip_actions && c.replay_with_replacement);
  EXPECT_FALSE(c.batch_norm);
  EXPECT_EQ(error_of([&] { validate(c, "cleanrl"); }), "");
  Config both = c;
  both.warmup_episodes = 2;
  EXPECT_NE(error_of([&] { validate(both, "x"); }).find("'warmup_steps' and warmup_episodes cannot both be > 0"),
            std::string::npos);
}

TEST(Config, TomlRoundTripsEveryKey) {
  Config c = paper_preset();
  c.seed = 77;
  c.ou_dt = 0.01;
  c.noise = "gauss";
  Config back;
  apply_toml(back, to_toml(c), "roundtrip");
  EXPECT_EQ(back, c);
  EXPECT_NE(back, report_preset());
}

TEST(Config, PresetKeyResetsThenOtherKeysOverride) {
  Config c;
  apply_toml(c, "gamma = 0.5\npreset = \"paper\"\n", "f.toml");
  EXPECT_EQ(c.gamma, 0.5);  // explicit keys win over the preset regardless of order
  EXPECT_EQ(c.tau, 0.001);
}

TEST(Config, OverridesParseEachType) {
  Config c;
  apply_override(c, "gamma=0.99");
  apply_override(c, "noise=gauss");
  apply_override(c, "scale_actions=true");
  apply_override(c, "actor_hidden=32,16");
  apply_override(c, "episodes=7");
  apply_override(c, "seed=5");
  EXPECT_EQ(c.gamma, 0.99);
  EXPECT_EQ(c.noise, "gauss");
  EXPECT_TRUE(c.scale_actions);
  EXPECT_EQ(c.actor_hidden, (std::vector<std::int64_t>{32, 16}));
  EXPECT_EQ(c.episodes, 7);
  EXPECT_EQ(c.seed, 5u);
}

TEST(Config, ErrorsNameTheKeyAndSource) {
  Config c;
  auto msg = error_of([&] { apply_toml(c, "gama = 0.9\n", "my.toml"); });
  EXPECT_NE(msg.find("my.toml"), std::string::npos) << msg;
  EXPECT_NE(msg.find("unknown key 'gama'"), std::string::npos) << msg;
  msg = error_of([&] { apply_toml(c, "gamma = \"high\"\n", "my.toml"); });
  EXPECT_NE(msg.find("'gamma' must be a number"), std::string::npos) << msg;
  msg = error_of([&] { apply_toml(c, "episodes = 1.5\n", "my.toml"); });
  EXPECT_NE(msg.find("'episodes' must be an integer"), std::string::npos) << msg;
  msg = error_of([&] { apply_toml(c, "gamma = [\n", "my.toml"); });
  EXPECT_NE(msg.find("my.toml:"), std::string::npos) << msg;
  msg = error_of([&] { apply_override(c, "nope=1"); });
  EXPECT_NE(msg.find("unknown key 'nope'"), std::string::npos) << msg;
  msg = error_of([&] { apply_override(c, "gamma"); });
  EXPECT_NE(msg.find("key=value"), std::string::npos) << msg;

  const std::pair<const char*, const char*> bad[] = {
      {"tau=0", "'tau'"},           {"tau=1.5", "'tau'"},          {"gamma=-0.1", "'gamma'"},
      {"gamma=1.01", "'gamma'"},    {"actor_lr=0", "'actor_lr'"},  {"critic_lr=-1", "'critic_lr'"},
      {"episodes=0", "'episodes'"}, {"batch_size=20000", "'batch_size'"},
      {"actor_hidden=0,64", "'actor_hidden'"}, {"critic_hidden=64,-3", "'critic_hidden'"},
      {"noise=pink", "'noise'"},    {"env=CartPole-v1", "'env'"},  {"ou_reset=sometimes", "'ou_reset'"},
      {"threads=0", "'threads'"},   {"eps_decay=0", "'eps_decay'"}, {"critic_action_layer=4", "'critic_action_layer'"},
      {"critic_action_layer=0", "'critic_action_layer'"},
  };
  for (const auto& [assignment, key] : bad) {
    Config d;
    apply_override(d, assignment);
    msg = error_of([&] { validate(d, "cfg.toml"); });
    EXPECT_NE(msg.find(key), std::string::npos) << assignment << ": " << msg;
    EXPECT_NE(msg.find("cfg.toml"), std::string::npos) << assignment << ": " << msg;
  }
  EXPECT_EQ(error_of([] { validate(report_preset(), "x"); }), "");
  EXPECT_EQ(error_of([] { validate(paper_preset(), "x"); }), "");
  // Any number of hidden layers; the action joins at one of the critic's layers.
  for (const char* ok : {"actor_hidden=64", "critic_hidden=32,32,32", "actor_hidden=[]", "critic_action_layer=3"}) {
    Config d;
    apply_override(d, ok);
    EXPECT_EQ(error_of([&] { validate(d, "x"); }), "") << ok;
  }
  Config one_row = paper_preset();  // batch norm needs two rows a minibatch
  one_row.batch_size = 1;
  msg = error_of([&] { validate(one_row, "x"); });
  EXPECT_NE(msg.find("'batch_size' must be >= 2 with batch_norm = true"), std::string::npos) << msg;
  one_row.batch_norm = false;
  EXPECT_EQ(error_of([&] { validate(one_row, "x"); }), "");
  Config one_layer;
  apply_override(one_layer, "critic_hidden=64");
  apply_override(one_layer, "critic_action_layer=3");
  msg = error_of([&] { validate(one_layer, "x"); });
  EXPECT_NE(msg.find("must be a layer of the critic: 1 to 2"), std::string::npos) << msg;
}

}  // namespace
}  // namespace ddpg
