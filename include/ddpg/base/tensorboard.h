#pragma once
// TensorBoard event files, written as training goes (the `tensorboard` config key), so that a run can be
// watched live and laid over CleanRL's, whose scalar names the run directory uses (run_directory.cpp).
//
// The format, from TensorFlow's record_writer and event.proto: a file of records, each
//   uint64 length (little-endian) | uint32 masked CRC-32C of the length | data | uint32 masked CRC-32C of data
// where masked(c) = ((c >> 15) | (c << 17)) + 0xa282ead8, and each record's data is a serialized Event:
//   Event   { double wall_time = 1; int64 step = 2; string file_version = 3; Summary summary = 5; }
//   Summary { repeated Value value = 1; }    Value { string tag = 1; float simple_value = 2; }
// The first record says file_version "brain.Event:2". Only these fields are written, by hand: a
// protobuf library would be a dependency for five fields.
#include <cstdint>
#include <fstream>
#include <string>

namespace ddpg {

// CRC-32C (Castagnoli, reflected polynomial 0x82F63B78), as TFRecord framing uses it.
std::uint32_t crc32c(const void* data, std::size_t size);

class EventFileWriter {
 public:
  EventFileWriter() = default;
  // A new events.out.tfevents.<seconds>.<host> file in `dir` (made if missing). A resumed run opens
  // another: TensorBoard reads every event file of a directory.
  explicit EventFileWriter(const std::string& dir);
  bool is_open() const { return out_.is_open(); }
  // One scalar at `step` (CleanRL's global_step: env steps), written through to the file.
  void scalar(const std::string& tag, std::int64_t step, double value);
  const std::string& path() const { return path_; }

 private:
  void write_record(const std::string& data);
  std::ofstream out_;
  std::string path_;
};

}  // namespace ddpg
