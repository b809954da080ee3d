#pragma once
#include <cstdlib>
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

namespace ddpg::test {

// A fresh directory for one test, under DDPG_TEST_TMP (set by ctest) or /tmp.
inline std::string temp_dir(const std::string& name) {
  const char* base = std::getenv("DDPG_TEST_TMP");
  const auto dir = std::filesystem::path(base ? base : "/tmp/ddpg-tests") / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir.string();
}

}  // namespace ddpg::test
