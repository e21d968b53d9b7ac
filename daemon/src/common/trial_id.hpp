#pragma once
/// @file A trial's id, sNNNN-tNNNN (session, 1-based trial): its CSV's name in the state
/// directory and its name in the API.

#include <string>

namespace qbeam::daemon {

/// "s0001-t0003" for session 1, trial 3 (1-based).
std::string trial_id(int session, int trial);

/// Whether `id` has the form sNNNN-tNNNN.
bool valid_trial_id(const std::string& id);

}  // namespace qbeam::daemon
