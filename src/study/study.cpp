// `ddpg study`: parsing a study file into its arms and runs. Running them is
// study_runner.cpp's; the statistics are study_report.cpp's.
#include "ddpg/study/study.h"


#include <filesystem>
#include <map>
#include <set>
#include <sstream>

#include <fmt/format.h>
#include <toml++/toml.h>

#include "ddpg/envs/registry.h"
#include "ddpg/base/errors.h"
#include "ddpg/base/run_files.h"

namespace ddpg {
namespace {

namespace fs = std::filesystem;

std::string toml_text(const toml::table& t) {
  std::ostringstream os;
  os << toml::toml_formatter{t};
  return os.str();
}

// An axis value as part of a directory name: true, 0.99, ou, 256-64.
std::string label(const toml::node& value) {
  std::string s;
  if (const auto* str = value.as_string()) {
    s = str->get();
  } else {
    toml::table t;
    t.insert("v", value);
    s = toml_text(t).substr(4);  // drop "v = "
  }
  std::string out;
  for (char c : s) {
    if (std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '_') out += c;
    else if ((c == ',' || c == ' ') && !out.empty() && out.back() != '-') out += '-';
  }
  if (!out.empty() && out.back() == '-') out.pop_back();  // "[ 8, 4 ]" -> 8-4
  return out;
}

// The values of one grid key: an array lists them, anything else is one value,
// and so is a list of integers for a list-valued key (actor_hidden = [256, 64];
// [[256, 64], [400, 300]] is an axis of two).
std::vector<const toml::node*> axis_values(const std::string& key, const toml::node& node, const std::string& where) {
  std::vector<const toml::node*> values;
  const auto* arr = node.as_array();
  if (arr && !(is_list_key(key) && arr->is_homogeneous<std::int64_t>())) {
    for (const auto& v : *arr) values.push_back(&v);
    if (values.empty()) throw UsageError(where + " is an empty list");
  } else {
    values.push_back(&node);
  }
  return values;
}

// A per-env table of a study file ([success_threshold], [slump], [goal]): every key an environment
// this build has, every value read into `into` by read(node) (nullopt: not of the table's shape).
template <typename T, typename Read>
void read_env_table(const toml::table& t, const std::string& name, const std::string& shape,
                    const std::string& source, std::map<std::string, T>& into, Read read) {
  if (!t.contains(name)) return;
  const toml::table* table = t[name].as_table();
  if (!table) throw UsageError(fmt::format("{}: '{}' must be a table of env = {}", source, name, shape));
  for (const auto& [key, node] : *table) {
    const std::string env(key.str());
    if (!is_registered_env(env))
      throw UsageError(fmt::format("{}: [{}] names an unknown environment '{}'", source, name, env));
    const std::optional<T> value = read(node);
    if (!value) throw UsageError(fmt::format("{}: [{}] '{}' must be {}", source, name, env, shape));
    into[env] = *value;
  }
}

// ---- parse: the study file's TOML, its top-level keys read and checked ---------------------

// The study file as read: what expanding it into arms needs.
struct StudyFile {
  std::string name;
  std::vector<std::uint64_t> seeds;
  toml::table common;  // [set]
  const toml::array* grids = nullptr;
  const toml::array* sweeps = nullptr;
  std::map<std::string, double> thresholds;  // env -> final test return counted as solved
  std::map<std::string, SlumpRule> slump_rules;
  std::map<std::string, double> goals;
  std::vector<std::pair<std::string, std::string>> primary;  // [comparisons] primary, as arm names
};

toml::table parse_toml(const std::string& text, const std::string& source) {
  try {
    return toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    throw UsageError(fmt::format("{} line {}: {}", source, e.source().begin.line, e.description()));
  }
}

std::vector<std::uint64_t> read_seeds(const toml::table& t, const std::string& source) {
  const toml::array* seeds = t["seeds"].as_array();
  if (!seeds || seeds->empty()) throw UsageError(source + ": key 'seeds' must be a non-empty list of integers");
  std::vector<std::uint64_t> out;
  std::set<std::uint64_t> seen;
  for (const auto& s : *seeds) {
    const auto v = s.value<std::int64_t>();
    if (!s.is_integer() || !v || *v < 0) throw UsageError(source + ": key 'seeds' must list non-negative integers");
    if (!seen.insert(static_cast<std::uint64_t>(*v)).second)
      throw UsageError(fmt::format("{}: key 'seeds' lists {} twice", source, *v));
    out.push_back(static_cast<std::uint64_t>(*v));
  }
  return out;
}

// The per-env tables: [success_threshold], [slump] and [goal], over their defaults.
void read_env_tables(const toml::table& t, const std::string& source, StudyFile& f) {
  const auto number = [](const toml::node& n) { return n.is_number() ? n.value<double>() : std::nullopt; };
  read_env_table(t, "success_threshold", "a number", source, f.thresholds, number);
  // Slumps: a test mean below level - drop after once reaching level (REPRODUCTION.md, "Slumps").
  // Pendulum: a swing-up policy scores about -150 to -260 here, a slumped one below -400. MountainCar:
  // 90 is reaching the goal in every test episode, below 0 is reaching it in none.
  f.slump_rules = {{"Pendulum-v1", {-300, 100}}, {"MountainCarContinuous-v0", {90, 90}}};
  read_env_table(t, "slump", "{ level = L, drop = D } with drop > 0", source, f.slump_rules,
                 [](const toml::node& n) -> std::optional<SlumpRule> {
                   const toml::table* rule = n.as_table();
                   const auto level = rule ? (*rule)["level"].value<double>() : std::nullopt;
                   const auto drop = rule ? (*rule)["drop"].value<double>() : std::nullopt;
                   if (!level || !drop || rule->size() != 2 || !(*drop > 0)) return std::nullopt;
                   return SlumpRule{*level, *drop};
                 });
  // The goal: a training episode whose return is above this reached it. MountainCar pays -0.1 a^2 a step
  // (|a| <= 1, 999 steps) and +100 at the goal: an episode without it returns <= 0, one with it > 0.
  f.goals = {{"MountainCarContinuous-v0", 0.0}};
  read_env_table(t, "goal", "a number", source, f.goals, number);
}

// [comparisons] primary = [["A", "B"], ...]: pairs of arm names (checked once the arms exist).
std::vector<std::pair<std::string, std::string>> read_primary(const toml::table& t, const std::string& source) {
  std::vector<std::pair<std::string, std::string>> out;
  if (!t.contains("comparisons")) return out;
  const toml::table* c = t["comparisons"].as_table();
  const std::string form = source + ": [comparisons] takes primary = [[\"arm A\", \"arm B\"], ...]";
  if (!c) throw UsageError(form);
  for (const auto& [key, node] : *c)
    if (key.str() != "primary") throw UsageError(fmt::format("{}: unknown key '{}' in [comparisons]", source, key.str()));
  const toml::array* pairs = (*c)["primary"].as_array();
  if (!pairs) throw UsageError(form);
  for (const auto& pair : *pairs) {
    const toml::array* two = pair.as_array();
    if (!two || two->size() != 2 || !(*two)[0].is_string() || !(*two)[1].is_string()) throw UsageError(form);
    out.emplace_back(*(*two)[0].value<std::string>(), *(*two)[1].value<std::string>());
  }
  return out;
}

StudyFile read_study_file(const toml::table& t, const std::string& source) {
  for (const auto& [key, node] : t) {
    const std::string k(key.str());
    if (k != "name" && k != "seeds" && k != "set" && k != "grid" && k != "sweep" && k != "success_threshold" &&
        k != "slump" && k != "goal" && k != "comparisons")
      throw UsageError(fmt::format("{}: unknown key '{}' (a study has name, seeds, [set], [[grid]], [[sweep]], "
                                   "[success_threshold], [slump], [goal] and [comparisons])",
                                   source, k));
  }
  StudyFile f;
  f.name = t["name"].value_or(std::string("study"));
  if (f.name.empty() || f.name.find('/') != std::string::npos)
    throw UsageError(source + ": key 'name' must be a non-empty name without '/'");
  f.seeds = read_seeds(t, source);
  if (t.contains("set")) {
    if (!t["set"].is_table()) throw UsageError(source + ": 'set' must be a table of config keys");
    f.common = *t["set"].as_table();
    if (f.common.contains("seed")) throw UsageError(source + ": 'seed' cannot be set (the study's 'seeds' list sets it)");
  }
  read_env_tables(t, source, f);
  f.primary = read_primary(t, source);
  f.grids = t["grid"].as_array();
  f.sweeps = t["sweep"].as_array();
  if (f.grids && !f.grids->is_array_of_tables()) throw UsageError(source + ": 'grid' must be [[grid]] tables");
  if (f.sweeps && !f.sweeps->is_array_of_tables()) throw UsageError(source + ": 'sweep' must be [[sweep]] tables");
  if ((!f.grids || f.grids->empty()) && (!f.sweeps || f.sweeps->empty()))
    throw UsageError(source + ": a study needs at least one [[grid]] or [[sweep]] table");
  return f;
}

void check_axis_key(const std::string& key, const std::string& where, const char* what) {
  if (key == "seed")
    throw UsageError(fmt::format("{}: 'seed' cannot be a {} key (the study's 'seeds' list sets it)", where, what));
}

// ---- expand: [[grid]] and [[sweep]] tables into arms, each validated as it is added ----------

class ArmBuilder {
 public:
  ArmBuilder(const StudyFile& file, Study& study) : file_(file), study_(study) {}
  // Every combination of the grid's listed values is an arm.
  void grid(const toml::table& grid, const std::string& where);
  // env and noise are crossed as in a grid, each combination a base arm; every other key is varied
  // alone around each base, one arm per value (a value equal to the base's is the base).
  void sweep(const toml::table& sweep, const std::string& where);

 private:
  Config config_of(const toml::table& keys, const std::string& where) const;
  const StudyArm& add(const toml::table& keys, const std::string& suffix, const std::string& where, StudyArm arm);
  std::string base_of(const toml::table& base_keys, const std::string& where);

  const StudyFile& file_;
  Study& study_;
  std::set<std::string> names_;
};

// [set] with `keys` on top, for the study's first seed.
Config ArmBuilder::config_of(const toml::table& keys, const std::string& where) const {
  toml::table merged = file_.common;
  for (const auto& [k, v] : keys) merged.insert_or_assign(k, v);
  Config config = report_preset();
  apply_toml(config, toml_text(merged), where);
  config.seed = file_.seeds.front();
  return config;
}

// One arm: names are [<preset>_]<env>_<noise><suffix>; a name seen before is refused.
const StudyArm& ArmBuilder::add(const toml::table& keys, const std::string& suffix, const std::string& where,
                                StudyArm arm) {
  const Config config = config_of(keys, where);
  // Arms of another preset than the report's say so first (studies/mujoco.toml mixes two).
  const std::string name =
      (config.preset == "report" ? "" : config.preset + "_") + config.env + "_" + config.noise + suffix;
  validate(config, where + " arm " + name);
  if (config.test_episodes < 1)
    throw UsageError(fmt::format("{} arm {}: key 'test_episodes' must be at least 1 in a study (its statistics "
                                 "are over the final noise-free test returns)",
                                 where, name));
  if (!names_.insert(name).second) throw UsageError(fmt::format("{}: arm '{}' appears twice in the study", where, name));
  arm.name = name;
  arm.config = config;
  if (const auto it = file_.thresholds.find(config.env); it != file_.thresholds.end())
    arm.success_threshold = it->second;
  else
    arm.success_threshold = make_env(config.env)->spec().reward_threshold;  // none: no success rate
  if (const auto it = file_.slump_rules.find(config.env); it != file_.slump_rules.end()) arm.slump = it->second;
  if (const auto it = file_.goals.find(config.env); it != file_.goals.end()) arm.goal_return = it->second;
  study_.arms.push_back(arm);
  return study_.arms.back();
}

void ArmBuilder::grid(const toml::table& grid, const std::string& where) {
  // Axes: env first, noise second, then the other keys in file (alphabetical) order.
  std::vector<std::string> keys;
  for (const auto& [key, node] : grid) keys.emplace_back(key.str());
  std::stable_sort(keys.begin(), keys.end(), [](const std::string& a, const std::string& b) {
    auto rank = [](const std::string& k) { return k == "env" ? 0 : k == "noise" ? 1 : 2; };
    return rank(a) < rank(b);
  });
  std::vector<std::vector<const toml::node*>> values;
  for (const auto& key : keys) {
    check_axis_key(key, where, "grid");
    values.push_back(axis_values(key, *grid.get(key), where + " key '" + key + "'"));
  }
  // Every combination, the first axis outermost (an odometer over `pick`).
  std::vector<std::size_t> pick(keys.size(), 0);
  for (;;) {
    toml::table chosen;
    StudyArm arm;
    std::string suffix;
    for (std::size_t i = 0; i < keys.size(); ++i) {
      const toml::node& v = *values[i][pick[i]];
      chosen.insert_or_assign(keys[i], v);
      arm.axes.emplace_back(keys[i], label(v));
      if (keys[i] != "env" && keys[i] != "noise" && values[i].size() > 1) suffix += "_" + keys[i] + "-" + label(v);
    }
    add(chosen, suffix, where, arm);
    std::size_t i = keys.size();
    while (i > 0 && ++pick[i - 1] == values[i - 1].size()) pick[--i] = 0;
    if (i == 0) break;
  }
}

// A sweep's base arm for these env and noise keys: the arm of that name another sweep added, or a new one.
std::string ArmBuilder::base_of(const toml::table& base_keys, const std::string& where) {
  const Config base_config = config_of(base_keys, where);
  const std::string base_name = base_config.env + "_" + base_config.noise;
  for (const auto& a : study_.arms) {
    if (a.name != base_name) continue;
    if (!a.sweep_base)
      throw UsageError(fmt::format("{}: the sweep's base arm '{}' is also an arm of a [[grid]]", where, base_name));
    return a.name;
  }
  StudyArm base_arm;
  base_arm.sweep_base = true;
  return add(base_keys, "", where, base_arm).name;
}

void ArmBuilder::sweep(const toml::table& sweep, const std::string& where) {
  std::vector<const toml::node*> envs{nullptr}, noises{nullptr};
  std::vector<std::string> swept;
  for (const auto& [key, node] : sweep) {
    const std::string k(key.str());
    check_axis_key(k, where, "sweep");
    if (k == "env") envs = axis_values(k, node, where + " key 'env'");
    else if (k == "noise") noises = axis_values(k, node, where + " key 'noise'");
    else swept.push_back(k);
  }
  if (swept.empty())
    throw UsageError(where + ": a sweep needs a key to vary besides env and noise (use [[grid]] for a plain arm)");
  for (const toml::node* env : envs)
    for (const toml::node* noise : noises) {
      toml::table base_keys;
      if (env) base_keys.insert("env", *env);
      if (noise) base_keys.insert("noise", *noise);
      const std::string base = base_of(base_keys, where);
      const Config base_config = config_of(base_keys, where);
      for (const auto& key : swept)
        for (const toml::node* v : axis_values(key, *sweep.get(key), where + " key '" + key + "'")) {
          toml::table keys = base_keys;
          keys.insert_or_assign(key, *v);
          if (config_of(keys, where) == base_config) continue;  // the base itself: shared by every axis
          StudyArm arm;
          arm.sweep_key = key;
          arm.sweep_value = label(*v);
          arm.sweep_of = base;
          add(keys, "_" + key + "-" + label(*v), where, arm);
        }
    }
}

// Every arm with every seed: the runs, runs/<arm>/seed<N>.
std::vector<StudyRun> runs_of(const Study& study) {
  std::vector<StudyRun> runs;
  for (std::size_t a = 0; a < study.arms.size(); ++a)
    for (auto seed : study.seeds) {
      StudyRun run;
      run.arm = static_cast<int>(a);
      run.seed = seed;
      run.config = study.arms[a].config;
      run.config.seed = seed;
      run.dir = fmt::format("runs/{}/seed{}", study.arms[a].name, seed);
      runs.push_back(run);
    }
  return runs;
}

}  // namespace

// The primary comparisons as arm indices: both arms must exist and train on one env.
std::vector<std::pair<int, int>> primary_pairs(const StudyFile& file, const Study& study, const std::string& source) {
  const auto index = [&](const std::string& name) {
    for (std::size_t i = 0; i < study.arms.size(); ++i)
      if (study.arms[i].name == name) return static_cast<int>(i);
    throw UsageError(fmt::format("{}: [comparisons] names an arm '{}' that the study does not have", source, name));
  };
  std::vector<std::pair<int, int>> out;
  for (const auto& [a, b] : file.primary) {
    const int i = index(a), j = index(b);
    if (i == j) throw UsageError(fmt::format("{}: [comparisons] compares arm '{}' with itself", source, a));
    if (study.arms[static_cast<std::size_t>(i)].config.env != study.arms[static_cast<std::size_t>(j)].config.env)
      throw UsageError(fmt::format("{}: [comparisons] '{}' and '{}' train on different envs", source, a, b));
    out.emplace_back(i, j);
  }
  return out;
}

Study parse_study(const std::string& text, const std::string& source) {
  const toml::table t = parse_toml(text, source);
  const StudyFile file = read_study_file(t, source);
  Study study;
  study.text = text;
  study.name = file.name;
  study.seeds = file.seeds;
  ArmBuilder arms(file, study);
  for (std::size_t g = 0; file.grids && g < file.grids->size(); ++g)
    arms.grid(*file.grids->get(g)->as_table(), fmt::format("{} [[grid]] {}", source, g + 1));
  for (std::size_t w = 0; file.sweeps && w < file.sweeps->size(); ++w)
    arms.sweep(*file.sweeps->get(w)->as_table(), fmt::format("{} [[sweep]] {}", source, w + 1));
  study.runs = runs_of(study);
  study.primary = primary_pairs(file, study, source);
  return study;
}

Study load_study(const std::string& path) {
  std::string text;
  try {
    text = read_text_file(path);
  } catch (const Error& e) {
    throw UsageError(std::string("study file: ") + e.what());
  }
  return parse_study(text, path);
}

}  // namespace ddpg
