#pragma once
// Errors a user can act on. Thrown anywhere, caught once at the CLI boundary
// and turned into one line and an exit code.
#include <stdexcept>
#include <string>

namespace ddpg {

// Bad command-line input or configuration: exit code 2.
struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// A problem found while working (bad file, non-finite number, I/O): exit code 1.
struct Error : std::runtime_error {
  using std::runtime_error::runtime_error;
};

}  // namespace ddpg
