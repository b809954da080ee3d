#pragma once
// Writing and reading the files of run and study directories.
//
// Every write is checked. A file is made in memory first, then written to a
// temporary file beside its target, fsync'ed and renamed over it, so that a
// full disk or a kill at any moment leaves the old file or the new one, never
// a part, and no temporary behind: a failure is an Error naming the file and
// the cause ("No space left on device").
#include <cstdint>
#include <string>
#include <vector>

namespace ddpg {

// FNV-1a 64: the checksum of checkpoints (their manifests) and of policy weights.
class Fnv1a64 {
 public:
  void add(const void* data, std::size_t size);
  std::uint64_t value() const { return h_; }
  std::string hex() const;  // 16 lowercase hex digits

 private:
  std::uint64_t h_ = 0xcbf29ce484222325ULL;
};
std::string fnv1a64_hex(const std::string& bytes);
std::string fnv1a64_hex_of_file(const std::string& path);

// Writes `bytes` to `path` atomically (top comment).
void write_file_atomically(const std::string& path, const std::string& bytes);
std::string read_text_file(const std::string& path);

// A CSV file written row by row. Each row is one checked write, undone if it
// fails part-way, so that the file only ever holds whole rows.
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
  static CsvWriter reopen(const std::string& path, std::int64_t offset);

  void row(const std::vector<std::string>& cells);
  const std::string& path() const { return path_; }
  std::int64_t offset() const { return offset_; }  // bytes of whole rows so far
  bool is_open() const { return fd_ >= 0; }

 private:
  std::string path_;
  int fd_ = -1;
  std::int64_t offset_ = 0;
};

// A whole CSV file (header and rows) as text, for write_file_atomically.
std::string csv_text(const std::vector<std::string>& header, const std::vector<std::vector<std::string>>& rows);

// Numbers as written to every output file: shortest text that reads back to
// the same double (17 significant digits at most).
std::string format_number(double value);
// A duration for progress lines: "4m05s", "1h09m"; "?" when unknown.
std::string duration_text(double seconds);

// Removes a directory tree. Not std::filesystem::remove_all: PyTorch 2.11's
// libtorch.so exports its own copy of that symbol, which crashes when ours binds to it.
void remove_tree(const std::string& path);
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
