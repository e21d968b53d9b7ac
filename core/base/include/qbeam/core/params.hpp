#pragma once
/// @file One declaration per parameter: key (with its unit), default, bounds and a sentence of
/// doc. The command line, config files, the API and docs/ all read these declarations.
///
/// A parameter group is an X-macro list of entries
///   X(type, member, key, unit, si_per_unit, default, min, max, doc)
/// where `member` is the SI field of the group's struct, `key` is the edge name in the edge unit
/// (cm, degrees), and SI value = edge value * si_per_unit.

#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

namespace qbeam {

enum class ParamKind { kReal, kInteger, kBoolean, kChoice };

struct ParamSpec {
  std::string_view key;   ///< e.g. "plant.viscous_friction_per_s"
  std::string_view unit;  ///< edge unit, e.g. "cm"; empty when dimensionless
  ParamKind kind = ParamKind::kReal;
  double default_value = 0.0;  ///< in the edge unit
  double min_value = 0.0;      ///< inclusive, edge unit
  double max_value = 0.0;      ///< inclusive, edge unit
  double si_per_unit = 1.0;    ///< SI value = edge value * si_per_unit
  std::string_view doc;
  std::span<const std::string_view> choices;  ///< kChoice: names, indexed by value
};

template <class T>
constexpr ParamKind param_kind() {
  if constexpr (std::is_same_v<T, bool>) {
    return ParamKind::kBoolean;
  } else if constexpr (std::is_enum_v<T>) {
    return ParamKind::kChoice;
  } else if constexpr (std::is_integral_v<T>) {
    return ParamKind::kInteger;
  } else {
    return ParamKind::kReal;
  }
}

/// Converts an SI value (a double, as stored in bindings) to the member's type.
template <class T>
constexpr T param_from_si(double si) {
  if constexpr (std::is_same_v<T, bool>) {
    return si != 0.0;
  } else if constexpr (std::is_enum_v<T>) {
    return static_cast<T>(static_cast<int>(si));
  } else if constexpr (std::is_integral_v<T>) {
    return static_cast<T>(si);
  } else {
    return si;
  }
}

template <class T>
constexpr double param_to_si(T value) {
  if constexpr (std::is_same_v<T, bool>) {
    return value ? 1.0 : 0.0;
  } else if constexpr (std::is_enum_v<T>) {
    return static_cast<double>(static_cast<int>(value));
  } else {
    return static_cast<double>(value);
  }
}

/// The names of an enum parameter's values, found by argument-dependent lookup of
/// `choice_names(T)` next to the enum.
template <class T>
constexpr std::span<const std::string_view> param_choices() {
  if constexpr (std::is_enum_v<T>) {
    return choice_names(T{});
  } else {
    return {};
  }
}

/// Declares a struct member with its declared default (converted to SI).
#define QBEAM_PARAM_MEMBER(type, member, key, unit, si_per_unit, def, lo, hi, doc) \
  type member = ::qbeam::param_from_si<type>((def) * (si_per_unit));

/// One binding of a declared parameter: `access` is the member path to the group inside Config
/// with its trailing dot (`plant.`), or nothing for a member of Config itself; `prefix` is the
/// key's group prefix ("plant.").
#define QBEAM_PARAM_BIND(Config, access, prefix, type, member, key, unit, scale, def, lo, hi, doc) \
  ::qbeam::ParamBinding<Config>{                                                                   \
      ::qbeam::ParamSpec{prefix key, unit, ::qbeam::param_kind<type>(), def, lo, hi, scale, doc,   \
                         ::qbeam::param_choices<type>()},                                          \
      [](Config& c, double si) { c.access member = ::qbeam::param_from_si<type>(si); },            \
      [](const Config& c) { return ::qbeam::param_to_si(c.access member); }},

/// Binds one declared parameter to its spec, for a table over Config.
template <class Config>
struct ParamBinding {
  ParamSpec spec;
  void (*set_si)(Config&, double);
  double (*get_si)(const Config&);
};

/// Parses `text` as a value of `spec` in its edge unit. Returns the error sentence (naming the
/// key, the value and the rule it broke) or nothing on success.
std::optional<std::string> parse_param_value(const ParamSpec& spec, std::string_view text,
                                             double& edge_value);

/// Formats an edge-unit value for humans and files (choice names, true/false, shortest number).
std::string format_param_value(const ParamSpec& spec, double edge_value);

/// A table of bindings for one configuration struct.
template <class Config>
class ParamTable {
 public:
  explicit ParamTable(std::span<const ParamBinding<Config>> bindings) : bindings_(bindings) {}

  [[nodiscard]] std::span<const ParamBinding<Config>> bindings() const { return bindings_; }

  [[nodiscard]] const ParamBinding<Config>* find(std::string_view key) const {
    for (const auto& binding : bindings_) {
      if (binding.spec.key == key) {
        return &binding;
      }
    }
    return nullptr;
  }

  /// Sets `key` from text in its edge unit; returns the error sentence on failure, leaving
  /// `config` untouched.
  std::optional<std::string> set(Config& config, std::string_view key,
                                 std::string_view text) const {
    const auto* binding = find(key);
    if (binding == nullptr) {
      return "unknown key '" + std::string(key) + "'";
    }
    double edge_value = 0.0;
    if (auto error = parse_param_value(binding->spec, text, edge_value)) {
      return error;
    }
    binding->set_si(config, edge_value * binding->spec.si_per_unit);
    return std::nullopt;
  }

  /// Applies "key=value" assignments in order; stops at the first bad one.
  std::optional<std::string> apply(Config& config, std::span<const std::string> assignments) const {
    for (const auto& assignment : assignments) {
      const auto eq = assignment.find('=');
      if (eq == std::string::npos || eq == 0) {
        return "'" + assignment + "' is not of the form key=value";
      }
      if (auto error = set(config, std::string_view(assignment).substr(0, eq),
                           std::string_view(assignment).substr(eq + 1))) {
        return error;
      }
    }
    return std::nullopt;
  }

  [[nodiscard]] double get_edge(const Config& config, const ParamBinding<Config>& binding) const {
    return binding.get_si(config) / binding.spec.si_per_unit;
  }

 private:
  std::span<const ParamBinding<Config>> bindings_;
};

}  // namespace qbeam
