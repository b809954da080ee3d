#pragma once
// A fixed piece of GPU work replayed as a CUDA graph: the first calls run it
// as it is (warm-up, on a side stream, as capture wants), the next one
// captures it and replays the capture, and every later call replays it. The
// work must read and write the same tensors on every call and must not wait
// for the host: it is launched once, as recorded, not run line by line again.
// On the CPU, or in a LibTorch without CUDA, a call simply runs the work.
#include <functional>
#include <memory>

#include <torch/types.h>

namespace ddpg {

class GraphedCall {
 public:
  GraphedCall(std::function<void()> work, torch::Device device, int warmup_calls = 3);
  ~GraphedCall();
  GraphedCall(const GraphedCall&) = delete;
  GraphedCall& operator=(const GraphedCall&) = delete;

  void operator()();
  bool captured() const;

 private:
  struct Graph;
  std::function<void()> work_;
  torch::Device device_;
  int warmup_calls_, calls_ = 0;
  std::unique_ptr<Graph> graph_;
};

}  // namespace ddpg
