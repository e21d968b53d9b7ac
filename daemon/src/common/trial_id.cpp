#include "common/trial_id.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <cstdio>

namespace qbeam::daemon {

std::string trial_id(int session, int trial) {
  std::array<char, 32> name{};
  std::snprintf(name.data(), name.size(), "s%04d-t%04d", session, trial);
  return name.data();
}

bool valid_trial_id(const std::string& id) {
  if (id.size() != 11 || id[0] != 's' || id[5] != '-' || id[6] != 't') {
    return false;
  }
  const auto digit = [&id](std::size_t i) {
    return std::isdigit(static_cast<unsigned char>(id[i])) != 0;
  };
  return std::ranges::all_of(std::array<std::size_t, 8>{1, 2, 3, 4, 7, 8, 9, 10}, digit);
}

}  // namespace qbeam::daemon
