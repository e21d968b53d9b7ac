#pragma once
/// @file Log lines for people and the journal: sd-daemon priority prefixes when stderr is the
/// journal (JOURNAL_STREAM is set), "qbeamd: " lines otherwise. Never called by the loop.

#include <string>

namespace qbeam::daemon {

inline constexpr int kLogErr = 3;
inline constexpr int kLogWarning = 4;
inline constexpr int kLogInfo = 6;

void log(int priority, const std::string& line);

}  // namespace qbeam::daemon
