#include "plant/firmata/rig_params.hpp"

#include <vector>

namespace qbeam::daemon {
namespace {

#define QBEAM_BIND_RIG(...) QBEAM_PARAM_BIND(RigParams, , "rig.", __VA_ARGS__)
const std::vector<ParamBinding<RigParams>> kRigBindings{QBEAM_RIG_PARAMS(QBEAM_BIND_RIG)};
const ParamTable<RigParams> kRigTable{kRigBindings};

}  // namespace

const ParamTable<RigParams>& rig_params() { return kRigTable; }

}  // namespace qbeam::daemon
