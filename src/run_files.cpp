#include "ddpg/run_files.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <fmt/format.h>

#include "ddpg/errors.h"

namespace ddpg {

namespace fs = std::filesystem;

CsvWriter::CsvWriter(const std::string& path, const std::vector<std::string>& header) : path_(path) {
  file_ = std::fopen(path.c_str(), "w");
  if (!file_) throw Error("cannot write '" + path + "': " + std::strerror(errno));
  row(header);
}

CsvWriter::~CsvWriter() {
  if (file_) std::fclose(file_);
}

CsvWriter::CsvWriter(CsvWriter&& other) noexcept : path_(std::move(other.path_)), file_(other.file_) {
  other.file_ = nullptr;
}

CsvWriter& CsvWriter::operator=(CsvWriter&& other) noexcept {
  if (this != &other) {
    if (file_) std::fclose(file_);
    path_ = std::move(other.path_);
    file_ = other.file_;
    other.file_ = nullptr;
  }
  return *this;
}

CsvWriter CsvWriter::reopen(const std::string& path, long offset) {
  CsvWriter w;
  w.path_ = path;
  std::error_code ec;
  if (!fs::exists(path, ec) || static_cast<long>(fs::file_size(path, ec)) < offset)
    throw Error("cannot resume: '" + path + "' is missing or shorter than at the checkpoint");
  fs::resize_file(path, static_cast<std::uintmax_t>(offset), ec);
  if (ec) throw Error("cannot truncate '" + path + "': " + ec.message());
  w.file_ = std::fopen(path.c_str(), "a");
  if (!w.file_) throw Error("cannot write '" + path + "': " + std::strerror(errno));
  return w;
}

long CsvWriter::offset() const { return file_ ? std::ftell(file_) : 0; }

void CsvWriter::row(const std::vector<std::string>& cells) {
  std::string line;
  for (std::size_t i = 0; i < cells.size(); ++i) line += (i ? "," : "") + cells[i];
  line += '\n';
  if (std::fwrite(line.data(), 1, line.size(), file_) != line.size() || std::fflush(file_) != 0)
    throw Error("cannot write '" + path_ + "': " + std::strerror(errno));
}

std::string format_number(double value) { return fmt::format("{}", value); }

std::string duration_text(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  const long t = std::lround(s);
  return t >= 3600 ? fmt::format("{}h{:02}m", t / 3600, t / 60 % 60) : fmt::format("{}m{:02}s", t / 60, t % 60);
}

void write_text_file(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  out.flush();
  if (!out) throw Error("cannot write '" + path + "': " + std::strerror(errno));
}

void remove_tree(const std::string& path) {
  std::error_code ec;
  if (fs::is_directory(fs::symlink_status(path, ec))) {
    std::vector<fs::path> children;
    for (const auto& e : fs::directory_iterator(path, ec)) children.push_back(e.path());
    for (const auto& c : children) remove_tree(c.string());
  }
  fs::remove(path, ec);
}

std::string read_text_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error("cannot read '" + path + "': " + std::strerror(errno));
  std::stringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

void create_run_directory(const std::string& path) {
  std::error_code ec;
  if (fs::exists(path, ec)) {
    if (!fs::is_directory(path, ec)) throw Error("output path '" + path + "' exists and is not a directory");
    if (!fs::is_empty(path, ec))
      throw Error("output directory '" + path + "' already exists and is not empty (choose another --out)");
  }
  fs::create_directories(path, ec);
  if (ec) throw Error("cannot create output directory '" + path + "': " + ec.message());
  // Probe writability now rather than after the first episode.
  const std::string probe = (fs::path(path) / ".write-test").string();
  std::FILE* f = std::fopen(probe.c_str(), "w");
  if (!f) throw Error("output directory '" + path + "' is not writable: " + std::strerror(errno));
  std::fclose(f);
  fs::remove(probe, ec);
}

DirectoryLock::DirectoryLock(const std::string& dir, const std::string& what) {
  const std::string file = (fs::path(dir) / ".lock").string();
  fd_ = ::open(file.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) throw Error("cannot create " + file + ": " + std::strerror(errno));
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    ::close(fd_);
    fd_ = -1;
    throw Error(what + " '" + dir + "' is in use by another ddpg process");
  }
}

DirectoryLock::~DirectoryLock() {
  if (fd_ >= 0) ::close(fd_);  // closing releases the lock
}

}  // namespace ddpg
