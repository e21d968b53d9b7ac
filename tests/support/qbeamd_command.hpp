#pragma once
// One run of the real qbeamd binary as a shell runs it: its exit status, stdout and stderr.

#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "support/build_paths.hpp"
#include "support/temp_dir.hpp"

namespace qbeam::test {

struct Outcome {
  int status = -1;
  std::string out;
  std::string err;
};

/// `qbeamd args` (shell words) with stdin from /dev/null; its output goes through files in `dir`.
inline Outcome run_qbeamd(const std::filesystem::path& dir, const std::string& args) {
  const std::filesystem::path out = dir / "stdout";
  const std::filesystem::path err = dir / "stderr";
  const std::string command =
      qbeamd_path() + " " + args + " >" + out.string() + " 2>" + err.string() + " </dev/null";
  const int raw = std::system(command.c_str());  // NOLINT(cert-env33-c): the binary under test
  Outcome run;
  run.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  run.out = slurp(out);
  run.err = slurp(err);
  return run;
}

}  // namespace qbeam::test
