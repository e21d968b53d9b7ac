#include "common/atomic_file.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace qbeam::daemon {

void write_file_atomically(const std::filesystem::path& path, const std::string& text) {
  // A name of its own per write: two threads may replace the same file (the network, by the API
  // and at a session's end) and must not write into one temporary file.
  static std::atomic<unsigned> counter{0};
  const std::filesystem::path tmp = path.string() + ".tmp." + std::to_string(::getpid()) + "." +
                                    std::to_string(counter.fetch_add(1));
  // A failed write leaves the old file as it was and no temporary behind (a full disk must not
  // fill further with half-written copies).
  const auto fail = [&](const std::string& what, int fd = -1) {
    const int error = errno;
    if (fd >= 0) {
      ::close(fd);
    }
    ::unlink(tmp.c_str());
    throw std::runtime_error(path.string() + ": " + what + ": " + std::strerror(error));
  };
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) {
    fail("cannot create");
  }
  std::size_t written = 0;
  while (written < text.size()) {
    const ssize_t n = ::write(fd, text.data() + written, text.size() - written);
    if (n < 0) {
      if (errno == EINTR) {
        continue;
      }
      fail("cannot write", fd);
    }
    written += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) {
    fail("cannot sync", fd);
  }
  if (::close(fd) != 0) {
    fail("cannot close");
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    fail("cannot rename into place");
  }
  const int dir_fd = ::open(path.parent_path().empty() ? "." : path.parent_path().c_str(),
                            O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir_fd >= 0) {
    ::fsync(dir_fd);
    ::close(dir_fd);
  }
}

std::string read_text_file(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::stringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

}  // namespace qbeam::daemon
