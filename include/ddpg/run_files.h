#pragma once
// The files of a run directory: CSV metrics and small text files.
#include <cstdio>
#include <string>
#include <vector>

namespace ddpg {

// A CSV file written row by row and flushed after each row, so that a run
// stopped at any moment leaves complete rows.
class CsvWriter {
 public:
  CsvWriter() = default;
  CsvWriter(const std::string& path, const std::vector<std::string>& header);
  ~CsvWriter();
  CsvWriter(const CsvWriter&) = delete;
  CsvWriter& operator=(const CsvWriter&) = delete;
  CsvWriter(CsvWriter&& other) noexcept;
  CsvWriter& operator=(CsvWriter&& other) noexcept;

  // Reopens an existing CSV for appending after dropping everything past byte
  // `offset` (the rows written after a checkpoint).
  static CsvWriter reopen(const std::string& path, long offset);

  void row(const std::vector<std::string>& cells);
  const std::string& path() const { return path_; }
  // Bytes written so far (every row is flushed).
  long offset() const;

 private:
  std::string path_;
  std::FILE* file_ = nullptr;
};

// Numbers as written to every output file: shortest text that reads back to
// the same double (17 significant digits at most).
std::string format_number(double value);
// A duration for progress lines: "4m05s", "1h09m"; "?" when unknown.
std::string duration_text(double seconds);

void write_text_file(const std::string& path, const std::string& text);
// Removes a directory tree. Not std::filesystem::remove_all: PyTorch 2.11's
// libtorch.so exports its own copy of that symbol, which crashes when ours binds to it.
void remove_tree(const std::string& path);
std::string read_text_file(const std::string& path);
// Creates the directory (and parents). Throws Error if it exists and is not
// empty, or cannot be created.
void create_run_directory(const std::string& path);

// An exclusive lock on a directory (flock on DIR/.lock), held while the
// object lives, so that two processes never write one run or one study.
// Throws Error naming `what` if another process holds it. The kernel drops
// it when the process dies, however it dies.
class DirectoryLock {
 public:
  DirectoryLock(const std::string& dir, const std::string& what);
  ~DirectoryLock();
  DirectoryLock(const DirectoryLock&) = delete;
  DirectoryLock& operator=(const DirectoryLock&) = delete;

 private:
  int fd_ = -1;
};

}  // namespace ddpg
