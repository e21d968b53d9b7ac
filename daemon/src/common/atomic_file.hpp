#pragma once
/// @file Files that are always whole: written to a temporary name beside them, synced, renamed.

#include <filesystem>
#include <string>

namespace qbeam::daemon {

/// Writes `text` to `path` atomically: temporary file in the same directory, fsync, rename,
/// fsync of the directory. On failure the old file is untouched, no temporary is left behind,
/// and std::runtime_error names the file and the step.
void write_file_atomically(const std::filesystem::path& path, const std::string& text);

/// The whole of a text file; empty when it cannot be read.
std::string read_text_file(const std::filesystem::path& path);

}  // namespace qbeam::daemon
