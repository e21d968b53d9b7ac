#pragma once
/// @file The daemon's one error base: a sentence naming what was wrong, and the exit status a
/// command ends with when nothing handles it. (The API's refusals are api::ApiError, which carry
/// an HTTP status and a code instead.)

#include <stdexcept>
#include <string>

namespace qbeam::daemon {

class Error : public std::runtime_error {
 public:
  Error(const std::string& message, int exit_status)
      : std::runtime_error(message), exit_status_(exit_status) {}
  [[nodiscard]] int exit_status() const { return exit_status_; }

 private:
  int exit_status_;
};

/// Bad input from outside (the command line, a config file): exit status 2.
class UsageError : public Error {
 public:
  explicit UsageError(const std::string& message) : Error(message, 2) {}
};

/// A serial port that cannot be opened, configured, read or written: exit status 1.
class SerialError : public Error {
 public:
  explicit SerialError(const std::string& message) : Error(message, 1) {}
};

}  // namespace qbeam::daemon
