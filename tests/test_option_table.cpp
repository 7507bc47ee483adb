// The option table (pipeline/option_table.hpp): every option is a CLI flag
// under its name and aliases, sets the same member as the table's setter,
// and out-of-range values are refused naming the option by the CLI and by
// validate_pipeline_options.
#include <catch2/catch.hpp>

#include <algorithm>
#include <set>
#include <string>
#include <vector>

#include <eadreg/pipeline/option_checks.hpp>
#include <eadreg/pipeline/option_table.hpp>
#include <eadreg/pipeline/presets.hpp>

#include "../tools/cli/pipeline_flags.hpp"

namespace {

using eadreg::OptionSpec;
using eadreg::OptionType;
using eadreg::OptionValue;

/// A value in range that differs from the kitti preset's.
OptionValue other_value(const OptionSpec& s) {
  const OptionValue current = s.get(eadreg::presets::kitti());
  const auto pick = [&current](OptionValue a, OptionValue b) { return a == current ? b : a; };
  switch (s.type) {
    case OptionType::integer: return pick(s.int_max, s.int_min);
    case OptionType::real:
    case OptionType::optional_real:
    case OptionType::auto_or_real: return pick(s.real_min, s.real_max);
    case OptionType::boolean: return !std::get<bool>(current);
    case OptionType::choice: return pick(s.choices.front(), s.choices.back());
    case OptionType::integer_list: return std::vector<long long>(s.min_items, s.int_max);
    case OptionType::real_list: return std::vector<double>(std::max<std::size_t>(s.min_items, 2), s.real_min);
  }
  return {};
}

/// A value just outside the range (none for booleans and choices).
OptionValue out_of_range(const OptionSpec& s) {
  switch (s.type) {
    case OptionType::integer: return s.int_min - 1;
    case OptionType::real:
    case OptionType::optional_real:
    case OptionType::auto_or_real: return s.real_min - 1.0;
    case OptionType::integer_list: return std::vector<long long>(s.min_items, s.int_max + 1);
    case OptionType::real_list: return std::vector<double>(std::max<std::size_t>(s.min_items, 1), s.real_max * 2.0);
    default: return std::monostate{};
  }
}

/// The value as the command line gives it: 8, 0.5, true, 1024,1024.
std::string cli_text(const OptionValue& v) {
  std::string text = eadreg::value_text(v);
  if (text.front() != '[') return text;
  std::string items;
  for (char c : text.substr(1, text.size() - 2)) {
    if (c != ' ') items += c;
  }
  return items;
}

eadreg::PipelineOptions from_cli(const std::vector<std::string>& argv) {
  const eadreg::cli::Args args(argv, eadreg::cli::option_flags(true), eadreg::cli::option_flags(false));
  eadreg::PipelineOptions o = eadreg::presets::kitti();
  eadreg::cli::apply_option_flags(args, o);
  return o;
}

}  // namespace

TEST_CASE("option table: names, aliases and keywords are distinct; the presets are in range", "[options]") {
  std::set<std::string> flags, keywords;
  for (const OptionSpec& s : eadreg::pipeline_option_table()) {
    CHECK(flags.insert(s.name).second);
    CHECK(keywords.insert(s.keyword()).second);
    for (const auto& a : s.cli_aliases) CHECK(flags.insert(a.name).second);
    for (const auto& a : s.python_aliases) CHECK(keywords.insert(a.name).second);
    for (const auto& preset : {eadreg::presets::kitti(), eadreg::presets::paper(), eadreg::presets::odometry()}) {
      INFO(s.name << " = " << eadreg::value_text(s.get(preset)));
      CHECK(eadreg::accepts(s, s.get(preset)));
    }
  }
}

TEST_CASE("option table: every option is a CLI flag, under its name and each alias, setting its member", "[options]") {
  for (const OptionSpec& s : eadreg::pipeline_option_table()) {
    const OptionValue value = other_value(s);
    eadreg::PipelineOptions expected = eadreg::presets::kitti();
    s.set(expected, value);
    INFO(s.name << " = " << eadreg::value_text(value));
    REQUIRE(s.get(expected) != s.get(eadreg::presets::kitti()));
    CHECK(s.get(from_cli({"--" + s.name, cli_text(value)})) == s.get(expected));
    for (const auto& a : s.cli_aliases) {
      INFO("alias --" << a.name);
      if (s.type == OptionType::boolean) {
        CHECK(s.get(from_cli({"--" + a.name})) == OptionValue(!a.inverted));
      } else {
        CHECK(s.get(from_cli({"--" + a.name, cli_text(value)})) == s.get(expected));
      }
    }
  }
  CHECK_THROWS_WITH(from_cli({"--K", "8", "--coarse.k", "9"}), Catch::Contains("set the same option (coarse.k)"));
  CHECK_THROWS_WITH(from_cli({"--gmm.enabled", "yes"}), Catch::Contains("--gmm.enabled: expected true or false"));
}

TEST_CASE("option table: out-of-range values are refused naming the option", "[options]") {
  for (const OptionSpec& s : eadreg::pipeline_option_table()) {
    const OptionValue bad = out_of_range(s);
    if (std::holds_alternative<std::monostate>(bad)) continue;
    INFO(s.name << " = " << eadreg::value_text(bad));
    CHECK_THROWS_WITH(from_cli({"--" + s.name, cli_text(bad)}), Catch::Contains("--" + s.name + ":"));
    eadreg::PipelineOptions o = eadreg::presets::kitti();
    s.set(o, bad);
    CHECK_THROWS_WITH(eadreg::validate_pipeline_options(o, "learned", true), Catch::Contains(s.name + " must be"));
  }
  CHECK_THROWS_WITH(from_cli({"--fine.state", "half"}), Catch::Contains("expected real, zero or noise"));
}

TEST_CASE("option table: the CLI's short names are all flags", "[options]") {
  const std::set<std::string> valued{"threads", "K", "fine-K", "steps", "clusters", "seed", "levels", "radius",
                                     "detector-sigma-power", "ground-band", "cliques", "hypotheses", "support-gate",
                                     "icp-normal-radius", "icp-normal-neighbours", "icp-normals", "icp-normal-voxel",
                                     "icp-normal-voxels", "icp-normal-min-spread", "icp-target-points",
                                     "min-consistent", "retry-K", "fine-state", "final-reweightings",
                                     "final-reweight-scale", "verify-confidence", "verify-inliers", "verify-structure",
                                     "verify-weak", "min-scene-std", "scale", "max-tilt"};
  const std::set<std::string> flags{"only-coarse", "no-gmm", "no-ground-mask"};
  const std::set<std::string> new_valued = eadreg::cli::option_flags(true), new_flags = eadreg::cli::option_flags(false);
  for (const std::string& name : valued) CHECK(new_valued.count(name) == 1);
  for (const std::string& name : flags) CHECK(new_flags.count(name) == 1);
}
