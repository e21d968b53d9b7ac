#include "common/log.hpp"

#include <cstdlib>
#include <iostream>

namespace qbeam::daemon {

void log(int priority, const std::string& line) {
  static const bool journal = std::getenv("JOURNAL_STREAM") != nullptr;
  if (journal) {
    std::cerr << "<" << priority << ">" << line << "\n";
  } else {
    std::cerr << "qbeamd: " << line << "\n";
  }
}

}  // namespace qbeam::daemon
