#pragma once
// One user-settable pipeline option: its name (the PipelineOptions member
// path, e.g. "coarse.k"), its type and range, a one-line help, the other
// names the CLI and Python accept for it, and how to read and write it.
// The table of every option: pipeline/option_table.hpp.
#include <algorithm>
#include <cstddef>
#include <functional>
#include <string>
#include <type_traits>
#include <utility>
#include <variant>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/pipeline/options.hpp"

namespace eadreg {

enum class OptionType { integer, real, boolean, choice, integer_list, real_list, optional_real, auto_or_real };

/// A value as every front end hands it over: none (an unset optional_real),
/// a bool, an integer, a real, a text (a choice, "auto") or a list.
using OptionValue =
    std::variant<std::monostate, bool, long long, double, std::string, std::vector<long long>, std::vector<double>>;

/// Another name of an option. For a boolean, `inverted` names its negation
/// (the CLI's --only-coarse sets fine.enabled = false).
struct OptionAlias {
  std::string name;
  bool inverted = false;
};

struct OptionSpec {
  std::string name;  ///< the member path in PipelineOptions
  OptionType type = OptionType::integer;
  long long int_min = 0, int_max = 0;     ///< integer, integer_list items
  double real_min = 0.0, real_max = 0.0;  ///< real, real_list items, optional_real, auto_or_real
  std::vector<std::string> choices;       ///< choice
  std::size_t min_items = 0;              ///< lists
  bool empty_is_default = false;          ///< lists: empty stands for the model's value
  std::string help;
  std::vector<OptionAlias> cli_aliases, python_aliases;
  std::function<void(PipelineOptions&, const OptionValue&)> set;
  std::function<OptionValue(const PipelineOptions&)> get;

  /// The Python keyword: the name with '.' replaced by '_'.
  std::string keyword() const {
    std::string k = name;
    for (char& c : k) c = c == '.' ? '_' : c;
    return k;
  }
  OptionSpec cli(std::string alias, bool inverted = false) && {
    cli_aliases.push_back({std::move(alias), inverted});
    return std::move(*this);
  }
  OptionSpec python(std::string alias, bool inverted = false) && {
    python_aliases.push_back({std::move(alias), inverted});
    return std::move(*this);
  }
  /// Runs `also` after every set (an option that writes two members).
  OptionSpec then(std::function<void(PipelineOptions&)> also) && {
    set = [first = std::move(set), also = std::move(also)](PipelineOptions& o, const OptionValue& v) {
      first(o, v);
      also(o);
    };
    return std::move(*this);
  }
};

namespace detail {

inline std::string number_text(double v) {
  std::string t = std::to_string(v);
  if (t.find('.') != std::string::npos) {
    while (t.back() == '0') t.pop_back();
    if (t.back() == '.') t.pop_back();
  }
  return t;
}

inline std::string choices_text(const std::vector<std::string>& choices) {
  std::string text;  // a, b or c
  for (std::size_t i = 0; i < choices.size(); ++i) {
    text += (i == 0 ? "" : i + 1 == choices.size() ? " or " : ", ") + choices[i];
  }
  return text;
}

}  // namespace detail

/// What the option takes, for help and errors: "an integer in [0, 64]".
inline std::string expected_text(const OptionSpec& s) {
  const std::string ints = "[" + std::to_string(s.int_min) + ", " + std::to_string(s.int_max) + "]";
  const std::string reals = "[" + detail::number_text(s.real_min) + ", " + detail::number_text(s.real_max) + "]";
  const std::string items = std::to_string(s.min_items) + " or more ";
  switch (s.type) {
    case OptionType::integer: return "an integer in " + ints;
    case OptionType::real: return "a number in " + reals;
    case OptionType::boolean: return "true or false";
    case OptionType::choice: return detail::choices_text(s.choices);
    case OptionType::integer_list: return items + "integers in " + ints;
    case OptionType::real_list: return items + "numbers in " + reals;
    case OptionType::optional_real: return "a number in " + reals + " or none (the model's)";
    case OptionType::auto_or_real: return "auto or a number in " + reals;
  }
  return "";
}

/// Whether `v` is a value the option accepts (its type and its range).
inline bool accepts(const OptionSpec& s, const OptionValue& v) {
  const auto in_ints = [&s](long long x) { return x >= s.int_min && x <= s.int_max; };
  const auto in_reals = [&s](double x) { return x >= s.real_min && x <= s.real_max; };  // false for NaN
  const auto list_size_ok = [&s](std::size_t n) { return (n == 0 && s.empty_is_default) || n >= s.min_items; };
  if (const auto* i = std::get_if<long long>(&v)) return s.type == OptionType::integer && in_ints(*i);
  if (const auto* r = std::get_if<double>(&v)) {
    return (s.type == OptionType::real || s.type == OptionType::optional_real || s.type == OptionType::auto_or_real) &&
           in_reals(*r);
  }
  if (const auto* t = std::get_if<std::string>(&v)) {
    if (s.type == OptionType::auto_or_real) return *t == "auto";
    return s.type == OptionType::choice && std::find(s.choices.begin(), s.choices.end(), *t) != s.choices.end();
  }
  if (const auto* l = std::get_if<std::vector<long long>>(&v)) {
    return s.type == OptionType::integer_list && list_size_ok(l->size()) && std::all_of(l->begin(), l->end(), in_ints);
  }
  if (const auto* l = std::get_if<std::vector<double>>(&v)) {
    return s.type == OptionType::real_list && list_size_ok(l->size()) && std::all_of(l->begin(), l->end(), in_reals);
  }
  if (std::holds_alternative<bool>(v)) return s.type == OptionType::boolean;
  return s.type == OptionType::optional_real;  // none
}

namespace detail {

struct ValueText {
  std::string operator()(std::monostate) const { return "none"; }
  std::string operator()(bool b) const { return b ? "true" : "false"; }
  std::string operator()(long long i) const { return std::to_string(i); }
  std::string operator()(double r) const { return number_text(r); }
  std::string operator()(const std::string& t) const { return t; }
  template <class T>
  std::string operator()(const std::vector<T>& list) const {
    std::string t = "[";
    for (std::size_t i = 0; i < list.size(); ++i) t += (i ? ", " : "") + (*this)(list[i]);
    return t + "]";
  }
};

}  // namespace detail

/// The value as text, for errors: 3, 0.5, true, auto, [1024, 1024], none.
inline std::string value_text(const OptionValue& v) { return std::visit(detail::ValueText{}, v); }

}  // namespace eadreg
