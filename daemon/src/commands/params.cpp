// `qbeamd params`: every key the daemon and the offline tools take.
#include "commands/params.hpp"

#include <ostream>

#include "config/serve_config.hpp"
#include "qbeam/core/experiment_config.hpp"

namespace qbeam::daemon {
namespace {

template <class Config>
void print_params(const ParamTable<Config>& table, bool markdown, std::ostream& out) {
  for (const auto& binding : table.bindings()) {
    const auto& spec = binding.spec;
    std::string lo = format_param_value(spec, spec.min_value);
    std::string hi = format_param_value(spec, spec.max_value);
    if (spec.kind == ParamKind::kChoice) {
      lo.clear();
      for (const auto& choice : spec.choices) {
        lo += (lo.empty() ? "" : ", ") + std::string(choice);
      }
      hi.clear();
    }
    const std::string def = format_param_value(spec, spec.default_value);
    if (markdown) {
      out << "| `" << spec.key << "` | " << spec.unit << " | " << def << " | " << lo << " | " << hi
          << " | " << spec.doc << " |\n";
    } else {
      out << spec.key << " = " << def << (spec.unit.empty() ? "" : " " + std::string(spec.unit))
          << "  [" << lo << (hi.empty() ? "" : " .. " + hi) << "]  " << spec.doc << "\n";
    }
  }
}

}  // namespace

int run_params_command(bool markdown, std::ostream& out) {
  if (markdown) {
    out << "| key | unit | default | min | max | meaning |\n|---|---|---|---|---|---|\n";
  }
  print_params(experiment_params(), markdown, out);
  print_params(serve_params(), markdown, out);
  print_params(rig_params(), markdown, out);
  return 0;
}

}  // namespace qbeam::daemon
