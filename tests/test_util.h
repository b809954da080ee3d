#pragma once
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <string>

#include <gtest/gtest.h>

#include "ddpg/base/run_files.h"

namespace ddpg::test {

// A fresh directory for one test, under DDPG_TEST_TMP (set by ctest) or /tmp.
inline std::string temp_dir(const std::string& name) {
  const char* base = std::getenv("DDPG_TEST_TMP");
  const auto dir = std::filesystem::path(base ? base : "/tmp/ddpg-tests") / name;
  // remove_tree, not std::filesystem::remove_all: on the GPU machine's LibTorch 2.11 build the test
  // binary's remove_all crashed on a directory left by an earlier run (2026-12-22).
  remove_tree(dir.string());
  std::filesystem::create_directories(dir);
  return dir.string();
}

// The message of the E that f throws, or "" when it throws none.
template <typename E>
std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const E& e) {
    return e.what();
  }
  return "";
}

}  // namespace ddpg::test
