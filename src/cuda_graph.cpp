#include "ddpg/cuda_graph.h"

#ifdef DDPG_HAVE_CUDA
#include <ATen/cuda/CUDAEvent.h>
#include <ATen/cuda/CUDAGraph.h>
#include <c10/cuda/CUDAGuard.h>
#include <c10/cuda/CUDAStream.h>
#endif

namespace ddpg {

#ifdef DDPG_HAVE_CUDA
struct GraphedCall::Graph {
  at::cuda::CUDAGraph graph;
};
#else
struct GraphedCall::Graph {};
#endif

GraphedCall::GraphedCall(std::function<void()> work, torch::Device device, int warmup_calls)
    : work_(std::move(work)), device_(device), warmup_calls_(warmup_calls) {}

GraphedCall::~GraphedCall() = default;

bool GraphedCall::captured() const { return graph_ != nullptr; }

void GraphedCall::operator()() {
#ifdef DDPG_HAVE_CUDA
  if (device_.is_cuda()) {
    if (graph_) {
      graph_->graph.replay();
      ++calls_;
      return;
    }
    // Warm-up and capture on a side stream, ordered after and before the caller's stream.
    const c10::cuda::CUDAGuard device_guard(device_);
    const auto current = c10::cuda::getCurrentCUDAStream();
    const auto side = c10::cuda::getStreamFromPool();
    at::cuda::CUDAEvent before, after;
    before.record(current);
    before.block(side);
    bool just_captured = false;
    {
      const c10::cuda::CUDAStreamGuard on_side(side);
      if (calls_ < warmup_calls_) {
        work_();
      } else {
        graph_ = std::make_unique<Graph>();
        graph_->graph.capture_begin();
        work_();
        graph_->graph.capture_end();
        just_captured = true;
      }
    }
    after.record(side);
    after.block(current);
    if (just_captured) graph_->graph.replay();  // capture recorded the work without doing it
    ++calls_;
    return;
  }
#endif
  work_();
  ++calls_;
}

}  // namespace ddpg
