#include "ddpg/base/process.h"

#include <fcntl.h>
#include <poll.h>
#include <sys/prctl.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdlib>
#include <cstring>

#include "ddpg/base/errors.h"

namespace ddpg {
namespace {

int exit_code_of(int status) { return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status); }

}  // namespace

std::string find_on_path(const std::string& program) {
  if (program.find('/') != std::string::npos) return ::access(program.c_str(), X_OK) == 0 ? program : "";
  const char* path = std::getenv("PATH");
  std::string dirs = path ? path : "/usr/local/bin:/usr/bin:/bin";
  std::size_t start = 0;
  for (;;) {
    const auto colon = dirs.find(':', start);
    std::string dir = dirs.substr(start, colon == std::string::npos ? std::string::npos : colon - start);
    if (dir.empty()) dir = ".";
    const std::string candidate = dir + "/" + program;
    if (::access(candidate.c_str(), X_OK) == 0) return candidate;
    if (colon == std::string::npos) return "";
    start = colon + 1;
  }
}

ChildProcess::ChildProcess(const std::vector<std::string>& argv, const SpawnOptions& options) {
  if (argv.empty()) throw Error("no program to run");
  // Everything the child needs is made before fork, so that the child calls
  // only async-signal-safe functions.
  const std::string program = find_on_path(argv[0]);
  if (program.empty()) throw Error("cannot find the program '" + argv[0] + "' (not on PATH)");
  std::vector<std::string> args = argv;
  std::vector<char*> cargs;
  for (auto& a : args) cargs.push_back(a.data());
  cargs.push_back(nullptr);
  int out_fd = -1;
  if (!options.output.empty()) {
    out_fd = ::open(options.output.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (out_fd < 0) throw Error("cannot write '" + options.output + "': " + std::strerror(errno));
  }
  const pid_t parent = ::getpid();
  pid_ = ::fork();
  if (pid_ < 0) {
    const int err = errno;
    if (out_fd >= 0) ::close(out_fd);
    throw Error(std::string("cannot start '") + argv[0] + "': " + std::strerror(err));
  }
  if (pid_ == 0) {
    if (options.own_process_group) ::setpgid(0, 0);
    if (options.stop_with_parent) {
      ::prctl(PR_SET_PDEATHSIG, SIGTERM);
      if (::getppid() != parent) ::_exit(143);  // the parent died before prctl
    }
    if (out_fd >= 0) {
      ::dup2(out_fd, STDOUT_FILENO);
      ::dup2(out_fd, STDERR_FILENO);
    } else if (options.stdout_to_stderr) {
      ::dup2(STDERR_FILENO, STDOUT_FILENO);
    }
    ::execv(program.c_str(), cargs.data());
    const char msg[] = "ddpg: cannot execute a child program\n";
    (void)!::write(STDERR_FILENO, msg, sizeof msg - 1);
    ::_exit(127);
  }
  if (out_fd >= 0) ::close(out_fd);
  pidfd_ = static_cast<int>(::syscall(SYS_pidfd_open, pid_, 0));
  if (pidfd_ < 0) {
    const int err = errno;
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, nullptr, 0);
    throw Error(std::string("cannot watch a child process (pidfd_open, Linux 5.3 or newer): ") + std::strerror(err));
  }
  ::fcntl(pidfd_, F_SETFD, FD_CLOEXEC);
}

ChildProcess::~ChildProcess() {
  if (pidfd_ >= 0) ::close(pidfd_);
}

void ChildProcess::signal(int sig) const {
  if (!exit_code_) ::kill(pid_, sig);
}

bool ChildProcess::reap() {
  if (exit_code_) return true;
  int status = 0;
  const pid_t r = ::waitpid(pid_, &status, WNOHANG);
  if (r == pid_) exit_code_ = exit_code_of(status);
  return exit_code_.has_value();
}

int ChildProcess::wait() {
  while (!exit_code_) {
    int status = 0;
    const pid_t r = ::waitpid(pid_, &status, 0);
    if (r == pid_) exit_code_ = exit_code_of(status);
    else if (r < 0 && errno != EINTR) throw Error(std::string("cannot wait for a child process: ") + std::strerror(errno));
  }
  return *exit_code_;
}

std::vector<ChildProcess*> wait_for_children(const std::vector<ChildProcess*>& children, std::chrono::milliseconds timeout,
                                             int wake_fd) {
  std::vector<pollfd> fds;
  for (const auto* c : children) fds.push_back({c->wait_fd(), POLLIN, 0});
  if (wake_fd >= 0) fds.push_back({wake_fd, POLLIN, 0});
  const int rc = ::poll(fds.data(), fds.size(), static_cast<int>(timeout.count()));
  if (rc < 0 && errno != EINTR) throw Error(std::string("cannot wait for child processes: ") + std::strerror(errno));
  std::vector<ChildProcess*> ended;
  for (std::size_t i = 0; i < children.size(); ++i)
    if (rc > 0 && (fds[i].revents & (POLLIN | POLLHUP)) && children[i]->reap()) ended.push_back(children[i]);
  return ended;
}

}  // namespace ddpg
