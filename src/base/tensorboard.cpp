#include "ddpg/base/tensorboard.h"

#include <unistd.h>

#include <array>
#include <chrono>
#include <cstring>
#include <filesystem>

#include <fmt/format.h>

#include "ddpg/base/errors.h"

namespace ddpg {
namespace {

std::array<std::uint32_t, 256> crc_table() {
  std::array<std::uint32_t, 256> t{};
  for (std::uint32_t i = 0; i < 256; ++i) {
    std::uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1) ? (c >> 1) ^ 0x82F63B78u : c >> 1;
    t[i] = c;
  }
  return t;
}

std::uint32_t masked_crc(const void* data, std::size_t size) {
  const std::uint32_t c = crc32c(data, size);
  return ((c >> 15) | (c << 17)) + 0xa282ead8u;
}

// Protocol buffers' wire format: a key is (field << 3) | wire type; varints 7 bits at a time.
void varint(std::string& out, std::uint64_t v) {
  while (v >= 0x80) {
    out.push_back(static_cast<char>((v & 0x7f) | 0x80));
    v >>= 7;
  }
  out.push_back(static_cast<char>(v));
}
template <typename T>
void fixed(std::string& out, T v) {  // little-endian, as this (x86-64, AArch64) machine stores it
  char bytes[sizeof(T)];
  std::memcpy(bytes, &v, sizeof(T));
  out.append(bytes, sizeof(T));
}
void length_delimited(std::string& out, int field, const std::string& bytes) {
  varint(out, static_cast<std::uint64_t>(field) << 3 | 2);
  varint(out, bytes.size());
  out += bytes;
}
std::string event(double wall_time, std::int64_t step) {
  std::string e;
  varint(e, 1 << 3 | 1);  // wall_time: double
  fixed(e, wall_time);
  varint(e, 2 << 3 | 0);  // step: int64
  varint(e, static_cast<std::uint64_t>(step));
  return e;
}
double now() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

}  // namespace

std::uint32_t crc32c(const void* data, std::size_t size) {
  static const std::array<std::uint32_t, 256> table = crc_table();
  std::uint32_t c = 0xFFFFFFFFu;
  const auto* p = static_cast<const unsigned char*>(data);
  for (std::size_t i = 0; i < size; ++i) c = table[(c ^ p[i]) & 0xff] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

EventFileWriter::EventFileWriter(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  char host[256] = "localhost";
  ::gethostname(host, sizeof(host) - 1);
  const double t = now();
  path_ = (std::filesystem::path(dir) / fmt::format("events.out.tfevents.{}.{}", static_cast<long long>(t), host)).string();
  // Two files of one second and host (a quick resume): the second gets a suffix, not the first's bytes.
  for (int n = 1; std::filesystem::exists(path_, ec); ++n)
    path_ = (std::filesystem::path(dir) / fmt::format("events.out.tfevents.{}.{}.{}", static_cast<long long>(t), host, n)).string();
  out_.open(path_, std::ios::binary);
  if (!out_) throw Error("cannot write the TensorBoard event file " + path_);
  std::string e = event(t, 0);
  length_delimited(e, 3, "brain.Event:2");
  write_record(e);
}

void EventFileWriter::scalar(const std::string& tag, std::int64_t step, double value) {
  std::string v;
  length_delimited(v, 1, tag);
  varint(v, 2 << 3 | 5);  // simple_value: float
  fixed(v, static_cast<float>(value));
  std::string summary;
  length_delimited(summary, 1, v);
  std::string e = event(now(), step);
  length_delimited(e, 5, summary);
  write_record(e);
}

void EventFileWriter::write_record(const std::string& data) {
  std::string r;
  const std::uint64_t n = data.size();
  fixed(r, n);
  fixed(r, masked_crc(r.data(), 8));
  r += data;
  fixed(r, masked_crc(data.data(), data.size()));
  out_.write(r.data(), static_cast<std::streamsize>(r.size()));
  out_.flush();  // watched live: each record reaches the file as it is written
  if (!out_) throw Error("cannot write the TensorBoard event file " + path_ + " (disk full?)");
}

}  // namespace ddpg
