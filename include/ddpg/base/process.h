#pragma once
// Child processes, started with fork + exec (no shell, so no quoting of
// paths) and waited for without polling (a pidfd per child, in poll()). Used
// by `ddpg study` (its training runs), the study's figures (python) and MP4
// output (ffmpeg).
#include <sys/types.h>

#include <chrono>
#include <optional>
#include <string>
#include <vector>

namespace ddpg {

struct SpawnOptions {
  std::string output;              // append stdout and stderr to this file ("": the parent's)
  bool own_process_group = false;  // a Ctrl-C at the terminal reaches the parent only
  bool stop_with_parent = false;   // SIGTERM to the child when the parent dies
  bool stdout_to_stderr = false;   // the child's stdout goes to the parent's stderr
};

class ChildProcess {
 public:
  // Starts argv[0] (a path, or a name looked up on PATH) with argv. Throws
  // Error when the program cannot be found or the process cannot be made.
  ChildProcess(const std::vector<std::string>& argv, const SpawnOptions& options = {});
  ~ChildProcess();
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  pid_t pid() const { return pid_; }
  bool exited() const { return exit_code_.has_value(); }
  // The exit status, 128 + the signal's number when a signal ended it.
  std::optional<int> exit_code() const { return exit_code_; }
  void signal(int sig) const;
  // Blocks until the child ends (a signal that interrupts the wait is waited through).
  int wait();
  // Collects the exit status if the child has ended; does not block.
  bool reap();
  int wait_fd() const { return pidfd_; }  // readable once the child has ended

 private:
  pid_t pid_ = -1;
  int pidfd_ = -1;
  std::optional<int> exit_code_;
};

// Waits until one of `children` ends, `timeout` passes, a signal arrives or
// `wake_fd` (when >= 0) becomes readable. Returns the children that ended, reaped.
std::vector<ChildProcess*> wait_for_children(const std::vector<ChildProcess*>& children,
                                             std::chrono::milliseconds timeout, int wake_fd = -1);

// The path of `program` on PATH (as `command -v` finds it), or "" when it is not there.
std::string find_on_path(const std::string& program);

}  // namespace ddpg
