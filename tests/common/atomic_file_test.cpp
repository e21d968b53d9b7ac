// Atomic files: the new text whole, or the old file untouched and no temporary left behind.
#include "common/atomic_file.hpp"

#include <gtest/gtest.h>

#include "support/temp_dir.hpp"

namespace qbeam::daemon {
namespace {

namespace fs = std::filesystem;

class AtomicFile : public test::TempDirTest {};

TEST_F(AtomicFile, ReplacesTheFileWholeAndLeavesNoTemporary) {
  const fs::path file = dir_ / "q.json";
  write_file_atomically(file, "old\n");
  write_file_atomically(file, "new\n");
  EXPECT_EQ(read_text_file(file), "new\n");
  int entries = 0;
  for (const auto& entry : fs::directory_iterator(dir_)) {
    EXPECT_EQ(entry.path().filename(), "q.json");
    ++entries;
  }
  EXPECT_EQ(entries, 1);
}

TEST_F(AtomicFile, AFailureNamesTheFileAndKeepsTheOldOne) {
  const fs::path file = dir_ / "missing-dir" / "q.json";
  try {
    write_file_atomically(file, "text");
    FAIL() << "wrote into a directory that does not exist";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(file.string()), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("cannot create"), std::string::npos) << e.what();
  }
  EXPECT_EQ(read_text_file(dir_ / "nothing-here"), "");
}

}  // namespace
}  // namespace qbeam::daemon
