#pragma once
// Minimal command-line parsing for the eadreg tool: positional arguments and
// --name value / --flag options, with errors that say what was expected.
#include <map>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

namespace eadreg::cli {

/// Thrown for a bad command line; main() prints it with the usage and exits 2.
class usage_error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// "a,b,,c," -> {"a", "b", "", "c", ""}: every item, the empty ones too,
/// so that a list option can refuse them.
inline std::vector<std::string> split_commas(const std::string& text) {
  std::vector<std::string> items(1);
  for (char c : text) {
    if (c == ',') {
      items.emplace_back();
    } else {
      items.back() += c;
    }
  }
  return items;
}

class Args {
 public:
  /// `valued` options take a value; `flags` take none. Anything else is an
  /// error, and so is an option given twice (no option is repeatable: the
  /// second value would silently win).
  Args(const std::vector<std::string>& argv, const std::set<std::string>& valued, const std::set<std::string>& flags) {
    std::string last_flag;
    for (std::size_t i = 0; i < argv.size(); ++i) {
      const std::string& a = argv[i];
      if (a.size() > 2 && a.compare(0, 2, "--") == 0) {
        const std::string name = a.substr(2);
        if (flags_.count(name) || values_.count(name)) {
          throw usage_error("option " + a + " is given twice; give each option once");
        }
        if (flags.count(name)) {
          flags_.insert(name);
          last_flag = name;
          continue;
        } else if (valued.count(name)) {
          if (i + 1 >= argv.size()) throw usage_error("option --" + name + " needs a value");
          values_[name] = argv[++i];
        } else {
          throw usage_error("unknown option " + a);
        }
      } else if (a.size() > 1 && a[0] == '-' && a[1] != '-' && a[1] != '.' && !(a[1] >= '0' && a[1] <= '9')) {
        // "-K 8" would otherwise become two scan names.
        throw usage_error("unknown option " + a + " (options start with two dashes: -" + a + ")");
      } else {
        positional_.push_back(a);
        after_flag_.push_back(last_flag);
      }
      last_flag.clear();
    }
  }

  const std::vector<std::string>& positional() const { return positional_; }

  /// "found N: 'a' 'b' 'c'", plus a hint when a positional follows a flag
  /// (e.g. `register A B --json out.json`, where --json takes no value).
  std::string describe_positional() const {
    std::string out = "found " + std::to_string(positional_.size());
    for (const std::string& p : positional_) out += " '" + p + "'";
    for (std::size_t i = 0; i < positional_.size(); ++i) {
      if (!after_flag_[i].empty()) {
        out += " ('" + positional_[i] + "' follows --" + after_flag_[i] + ", which takes no value here)";
        break;
      }
    }
    return out;
  }
  bool flag(const std::string& name) const { return flags_.count(name) > 0; }
  bool has(const std::string& name) const { return values_.count(name) > 0; }

  std::string get(const std::string& name, const std::string& fallback) const {
    const auto it = values_.find(name);
    return it == values_.end() ? fallback : it->second;
  }
  std::string require(const std::string& name) const {
    const auto it = values_.find(name);
    if (it == values_.end()) throw usage_error("missing required option --" + name);
    return it->second;
  }
  long long integer(const std::string& name, long long fallback, long long min, long long max) const {
    if (!has(name)) return fallback;
    const std::string& text = values_.at(name);
    std::size_t used = 0;
    long long v = 0;
    try {
      v = std::stoll(text, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != text.size() || text.empty()) throw usage_error("--" + name + ": expected an integer, found '" + text + "'");
    if (v < min || v > max) {
      throw usage_error("--" + name + ": expected a value in [" + std::to_string(min) + ", " + std::to_string(max) +
                        "], found " + text);
    }
    return v;
  }
  double real(const std::string& name, double fallback, double min, double max) const {
    if (!has(name)) return fallback;
    const std::string& text = values_.at(name);
    std::size_t used = 0;
    double v = 0;
    try {
      v = std::stod(text, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != text.size() || text.empty() || !(v >= min && v <= max)) {
      throw usage_error("--" + name + ": expected a number in [" + std::to_string(min) + ", " + std::to_string(max) +
                        "], found '" + text + "'");
    }
    return v;
  }

 private:
  std::vector<std::string> positional_;
  std::vector<std::string> after_flag_;  // the flag just before each positional, or ""
  std::map<std::string, std::string> values_;
  std::set<std::string> flags_;
};

}  // namespace eadreg::cli
