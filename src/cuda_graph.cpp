#include "ddpg/cuda_graph.h"

#include <optional>

#ifdef DDPG_HAVE_CUDA
#include <ATen/cuda/CUDAEvent.h>
#include <ATen/cuda/CUDAGraph.h>
#include <c10/cuda/CUDAGuard.h>
#include <c10/cuda/CUDAStream.h>
#endif

namespace ddpg {

#ifdef DDPG_HAVE_CUDA
struct GraphedCall::Graph {
  std::optional<c10::cuda::CUDAStream> side;  // warm-up and capture on one stream (cuBLAS sets up per stream)
  at::cuda::CUDAGraph graph;
  bool captured = false;
};
#else
struct GraphedCall::Graph {};
#endif

GraphedCall::GraphedCall(std::function<void()> work, torch::Device device, int warmup_calls)
    : work_(std::move(work)), device_(device), warmup_calls_(warmup_calls) {}

GraphedCall::~GraphedCall() = default;

bool GraphedCall::captured() const {
#ifdef DDPG_HAVE_CUDA
  return graph_ && graph_->captured;
#else
  return false;
#endif
}

void GraphedCall::operator()() {
#ifdef DDPG_HAVE_CUDA
  if (device_.is_cuda()) {
    if (!graph_) graph_ = std::make_unique<Graph>();
    if (graph_->captured) {
      graph_->graph.replay();
      ++calls_;
      return;
    }
    // Warm-up and capture on a side stream, ordered after and before the caller's stream.
    const c10::cuda::CUDAGuard device_guard(device_);
    const auto current = c10::cuda::getCurrentCUDAStream();
    if (!graph_->side) graph_->side = c10::cuda::getStreamFromPool();
    const auto side = *graph_->side;
    at::cuda::CUDAEvent before, after;
    before.record(current);
    before.block(side);
    {
      const c10::cuda::CUDAStreamGuard on_side(side);
      if (calls_ < warmup_calls_) {
        work_();
      } else {
        graph_->graph.capture_begin();
        work_();
        graph_->graph.capture_end();
        graph_->captured = true;
      }
    }
    after.record(side);
    after.block(current);
    if (graph_->captured) graph_->graph.replay();  // capture recorded the work without doing it
    ++calls_;
    return;
  }
#endif
  work_();
  ++calls_;
}

}  // namespace ddpg
