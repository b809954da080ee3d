#pragma once
// Pictures of the environments, drawn like Gymnasium's renderers (with
// Cairo), and animations of episodes: GIF (giflib), a directory of PNG
// frames, or MP4 through an ffmpeg program when one is installed.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "ddpg/envs/env.h"

namespace ddpg {

// An opaque RGB picture, row-major, 3 bytes a pixel.
struct Image {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;
};

// Draws env's current state. `action` is the last action applied (the
// pendulum's torque arrow); `overlay` is a line of text drawn at the top.
// Throws ddpg::Error for an env it cannot draw.
Image draw_env(const Env& env, const std::vector<double>& action, const std::string& overlay, int width, int height);

class AnimationWriter {
 public:
  virtual ~AnimationWriter() = default;
  virtual void add(const Image& frame) = 0;
  // Writes the file (or the last frames); throws ddpg::Error on failure.
  virtual void finish() = 0;
};

// By the path: *.gif -> GIF, *.mp4 -> MP4 via ffmpeg, otherwise a directory
// of PNG frames (frame-00000.png, ...). Fails early, with a message naming
// the path, when it cannot be written.
std::unique_ptr<AnimationWriter> make_animation_writer(const std::string& path, double frames_per_second);

}  // namespace ddpg
