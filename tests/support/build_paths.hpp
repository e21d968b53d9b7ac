#pragma once
// Where the build tree and the source tree are, found at run time from the running binary's own
// path instead of compiled in: a compile that holds no absolute path gives the same object in a
// clone in another folder, so ccache hits there (CMakeLists.txt).

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>

namespace qbeam::test {

/// The build directory this binary belongs to: the nearest folder above it that holds
/// CMakeCache.txt.
inline const std::filesystem::path& build_dir() {
  static const std::filesystem::path dir = [] {
    std::filesystem::path at = std::filesystem::read_symlink("/proc/self/exe").parent_path();
    for (; !at.empty() && at != at.root_path(); at = at.parent_path()) {
      if (std::filesystem::is_regular_file(at / "CMakeCache.txt")) {
        return at;
      }
    }
    throw std::runtime_error("no CMakeCache.txt above /proc/self/exe: not run from a build tree");
  }();
  return dir;
}

/// The source tree the build was configured from (CMakeCache.txt's qbeam_SOURCE_DIR).
inline const std::string& source_dir() {
  static const std::string dir = [] {
    std::ifstream cache(build_dir() / "CMakeCache.txt");
    const std::string key = "qbeam_SOURCE_DIR:STATIC=";
    for (std::string line; std::getline(cache, line);) {
      if (line.rfind(key, 0) == 0) {
        return line.substr(key.size());
      }
    }
    throw std::runtime_error("CMakeCache.txt in " + build_dir().string() +
                             " names no qbeam_SOURCE_DIR");
  }();
  return dir;
}

/// The qbeamd binary of this build.
inline const std::string& qbeamd_path() {
  static const std::string path = (build_dir() / "daemon" / "qbeamd").string();
  return path;
}

}  // namespace qbeam::test
