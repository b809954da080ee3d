#pragma once
// The MuJoCo tasks drawn by MuJoCo's own renderer (render.cpp's draw_env uses it).
#include <cstdint>

namespace ddpg {

class Env;

// Draws a MuJoCo env's current state into rgb (width * height * 3 bytes, top row first) and
// returns true; false when env is not a MuJoCo task. Throws ddpg::Error when no OpenGL context
// can be made.
bool draw_mujoco(const Env& env, int width, int height, std::uint8_t* rgb);

}  // namespace ddpg
