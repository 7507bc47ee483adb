#pragma once
// The pipeline's command-line options, derived from the option table
// (eadreg/pipeline/option_table.hpp): every option is `--NAME VALUE` with
// NAME its PipelineOptions member path (--coarse.k 8, --gmm.enabled false),
// and each of its CLI aliases is another flag for it (--K 8); a boolean's
// alias is a flag without a value that sets it (--only-coarse:
// fine.enabled = false).
#include <map>
#include <set>
#include <string>
#include <type_traits>
#include <vector>

#include <eadreg/pipeline/option_table.hpp>

#include "args.hpp"

namespace eadreg::cli {

/// One command-line name of an option.
struct FlagName {
  const OptionSpec* spec = nullptr;
  bool valued = true;     ///< false: a boolean's alias, given without a value
  bool inverted = false;  ///< such an alias sets false
};

/// Every flag of every option, canonical names and aliases.
inline const std::map<std::string, FlagName>& option_flag_names() {
  static const std::map<std::string, FlagName> names = [] {
    std::map<std::string, FlagName> n;
    for (const OptionSpec& spec : pipeline_option_table()) {
      n[spec.name] = {&spec, true, false};
      const bool boolean = spec.type == OptionType::boolean;
      for (const OptionAlias& a : spec.cli_aliases) n[a.name] = {&spec, !boolean, a.inverted};
    }
    return n;
  }();
  return names;
}

/// A list option's value: comma-separated items, each read as a scalar option is.
template <class Item>
std::vector<Item> list_value(const std::string& flag, const std::string& text, const OptionSpec& spec) {
  std::vector<Item> items;
  for (const std::string& item : split_commas(text)) {
    if (item.empty()) {
      throw usage_error("--" + flag + ": expected " + expected_text(spec) + " separated by commas, found '" + text +
                        "' (an empty item)");
    }
    const Args one({"--" + flag, item}, {flag}, {});
    if constexpr (std::is_same_v<Item, long long>) {
      items.push_back(one.integer(flag, 0, spec.int_min, spec.int_max));
    } else {
      items.push_back(one.real(flag, 0.0, spec.real_min, spec.real_max));
    }
  }
  if (items.size() < spec.min_items) {
    throw usage_error("--" + flag + ": expected at least " + std::to_string(spec.min_items) + " values, found '" + text + "'");
  }
  return items;
}

/// The value given with `flag` (an option's name or alias), in the option's type and range.
inline OptionValue flag_value(const Args& args, const std::string& flag, const FlagName& f) {
  const OptionSpec& s = *f.spec;
  if (!f.valued) return !f.inverted;
  const std::string text = args.get(flag, "");
  switch (s.type) {
    case OptionType::integer: return args.integer(flag, 0, s.int_min, s.int_max);
    case OptionType::optional_real:
    case OptionType::real: return args.real(flag, 0.0, s.real_min, s.real_max);
    case OptionType::integer_list: return list_value<long long>(flag, text, s);
    case OptionType::real_list: return list_value<double>(flag, text, s);
    case OptionType::auto_or_real:
      if (text == "auto") return text;
      return args.real(flag, 0.0, s.real_min, s.real_max);
    case OptionType::boolean:
      if (text == "true" || text == "false") return text == "true";
      break;
    case OptionType::choice:
      if (accepts(s, text)) return text;
      break;
  }
  throw usage_error("--" + flag + ": expected " + expected_text(s) + ", found '" + text + "'");
}

/// Sets every option given on the command line; an option given under two names is refused.
inline void apply_option_flags(const Args& args, PipelineOptions& o) {
  std::map<const OptionSpec*, std::string> given;  // option -> the flag that set it
  for (const auto& [flag, f] : option_flag_names()) {
    if (!(f.valued ? args.has(flag) : args.flag(flag))) continue;
    const auto [it, first] = given.emplace(f.spec, flag);
    if (!first) throw usage_error("--" + it->second + " and --" + flag + " set the same option (" + f.spec->name + "); give one");
    f.spec->set(o, flag_value(args, flag, f));
  }
}

/// Value-taking flags (`valued`) or value-less ones of the table.
inline std::set<std::string> option_flags(bool valued) {
  std::set<std::string> flags;
  for (const auto& [flag, f] : option_flag_names()) {
    if (f.valued == valued) flags.insert(flag);
  }
  return flags;
}

/// The options' help, one line each: "  --coarse.k N (--K): K of ... [an integer in [0, 64]]".
inline std::string option_flags_help() {
  std::string help;
  for (const OptionSpec& s : pipeline_option_table()) {
    std::string aliases;
    for (const OptionAlias& a : s.cli_aliases) {
      aliases += (aliases.empty() ? "" : ", ") + ("--" + a.name) + (a.inverted ? " = false" : "");
    }
    help += "  --" + s.name + (aliases.empty() ? "" : " (" + aliases + ")") + ": " + s.help + " [" + expected_text(s) + "]\n";
  }
  return help;
}

}  // namespace eadreg::cli
