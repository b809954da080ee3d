// MuJoCo's renderer (mjv_ scene, mjr_ OpenGL) on an off-screen OSMesa context: Mesa's software
// OpenGL, so that `ddpg render` draws the MuJoCo tasks on a machine without a display or a GPU.
// The camera is Gymnasium's (v0.26.3) for its rgb_array frames: the model's "track" camera where it has
// one (HalfCheetah, Hopper, Walker2d, Humanoid), else its free camera as mujoco_rendering.py's
// _init_camera places it and the task's viewer_setup() moves it (InvertedPendulum, Pusher).
#include "mujoco_render.h"

#include <GL/osmesa.h>
#include <mujoco/mujoco.h>

#include <algorithm>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <tuple>
#include <vector>

#include "ddpg/envs/mujoco_env.h"
#include "ddpg/base/errors.h"

namespace ddpg {
namespace {

// One context, scene and model copy per model and frame size; rendering is single-threaded.
class Renderer {
 public:
  // `first` is the state of the first frame drawn, where Gymnasium's free camera takes its aim;
  // `distance`, where positive, is the task's viewer_setup() distance.
  Renderer(const mjModel* model, const mjData* first, double distance, int width, int height)
      : width_(width), height_(height), buffer_(width * height * 4) {
    context_ = OSMesaCreateContextExt(OSMESA_RGBA, 24, 8, 8, nullptr);
    if (!context_) throw Error("cannot create an OSMesa (software OpenGL) context for MuJoCo's renderer");
    if (!OSMesaMakeCurrent(context_, buffer_.data(), GL_UNSIGNED_BYTE, width_, height_)) {
      OSMesaDestroyContext(context_);
      throw Error("cannot make the OSMesa context current");
    }
    // The offscreen buffer takes its size from the model: a copy with this frame's.
    model_ = mj_copyModel(nullptr, model);
    model_->vis.global.offwidth = width;
    model_->vis.global.offheight = height;
    scratch_ = mj_makeData(model_);
    mjv_defaultOption(&option_);
    mjv_defaultScene(&scene_);
    mjr_defaultContext(&gl_);
    mjv_makeScene(model_, &scene_, 2000);
    mjr_makeContext(model_, &gl_, mjFONTSCALE_100);
    mjr_setBuffer(mjFB_OFFSCREEN, &gl_);
    mjv_defaultCamera(&camera_);  // what mujoco.MjvCamera() holds: azimuth 90, elevation -45
    const int track = mj_name2id(model_, mjOBJ_CAMERA, "track");
    if (track >= 0) {
      camera_.type = mjCAMERA_FIXED;
      camera_.fixedcamid = track;
    } else {
      // _init_camera: free, aimed at the median of the geoms' positions, at the model's extent.
      camera_.type = mjCAMERA_FREE;
      for (int axis = 0; axis < 3; ++axis) camera_.lookat[axis] = median_geom_position(first, axis);
      camera_.distance = distance > 0 ? distance : model_->stat.extent;
    }
  }
  ~Renderer() {
    make_current();
    mjr_freeContext(&gl_);
    mjv_freeScene(&scene_);
    mj_deleteData(scratch_);
    mj_deleteModel(model_);
    OSMesaDestroyContext(context_);
  }
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  bool has_offscreen_buffer() const { return gl_.currentBuffer == mjFB_OFFSCREEN; }

  void draw(const mjData* data, std::uint8_t* rgb) {
    make_current();
    // The scene is built from the renderer's own copy: mjv_updateScene takes a mutable mjData.
    mj_copyData(scratch_, model_, data);
    mjv_updateScene(model_, scratch_, &option_, nullptr, &camera_, mjCAT_ALL, &scene_);
    const mjrRect viewport{0, 0, width_, height_};
    mjr_render(viewport, &scene_, &gl_);
    std::vector<std::uint8_t> bottom_up(static_cast<std::size_t>(width_) * height_ * 3);
    mjr_readPixels(bottom_up.data(), nullptr, viewport, &gl_);
    const std::size_t row = static_cast<std::size_t>(width_) * 3;
    for (int y = 0; y < height_; ++y)  // OpenGL's rows start at the bottom
      std::copy_n(bottom_up.data() + static_cast<std::size_t>(height_ - 1 - y) * row, row, rgb + y * row);
  }

 private:
  // np.median over the geoms' positions on one axis (the mean of the middle two for an even count).
  double median_geom_position(const mjData* data, int axis) const {
    std::vector<double> x(static_cast<std::size_t>(model_->ngeom));
    for (int g = 0; g < model_->ngeom; ++g) x[static_cast<std::size_t>(g)] = data->geom_xpos[3 * g + axis];
    if (x.empty()) return 0.0;
    std::sort(x.begin(), x.end());
    const std::size_t n = x.size();
    return n % 2 ? x[n / 2] : (x[n / 2 - 1] + x[n / 2]) / 2;
  }
  void make_current() {
    if (!OSMesaMakeCurrent(context_, buffer_.data(), GL_UNSIGNED_BYTE, width_, height_))
      throw Error("cannot make the OSMesa context current");
  }
  int width_, height_;
  std::vector<unsigned char> buffer_;
  OSMesaContext context_ = nullptr;
  mjModel* model_ = nullptr;
  mjData* scratch_ = nullptr;  // the frame's copy of the env's data
  mjvScene scene_{};
  mjvCamera camera_{};
  mjvOption option_{};
  mjrContext gl_{};
};

}  // namespace

bool draw_mujoco(const Env& env, int width, int height, std::uint8_t* rgb) {
  const auto* m = dynamic_cast<const MujocoEnv*>(&env);
  if (!m) return false;
  // Keyed by the task's id: every env of one id loads the same model file.
  static std::map<std::tuple<std::string, int, int>, std::unique_ptr<Renderer>> renderers;
  // The tasks whose viewer_setup() moves Gymnasium's free camera away from the model's extent.
  static const std::map<std::string, double> viewer_distance = {{"Pusher-v4", 4.0}};
  auto& r = renderers[{env.spec().id, width, height}];
  if (!r) {
    const auto moved = viewer_distance.find(env.spec().id);
    const double distance = moved == viewer_distance.end() ? 0.0 : moved->second;
    auto made = std::make_unique<Renderer>(m->model(), m->data(), distance, width, height);
    if (!made->has_offscreen_buffer()) throw Error("MuJoCo's renderer has no offscreen buffer on this OpenGL");
    r = std::move(made);
  }
  r->draw(m->data(), rgb);
  return true;
}

}  // namespace ddpg
