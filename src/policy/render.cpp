#include "ddpg/policy/render.h"

#include "ddpg/base/process.h"

#include <cairo.h>
#include <gif_lib.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <filesystem>

#include <fmt/format.h>

#include "ddpg/envs/mountain_car_continuous.h"
#include "ddpg/envs/mujoco_env.h"
#include "ddpg/envs/pendulum.h"
#include "ddpg/base/errors.h"
#include "ddpg/base/run_files.h"
#include "mujoco_render.h"

namespace ddpg {
namespace fs = std::filesystem;
namespace {

struct Rgb {
  double r, g, b;
};
constexpr Rgb kRod{204 / 255.0, 77 / 255.0, 77 / 255.0};  // Gymnasium's pendulum colour
constexpr Rgb kArrow{40 / 255.0, 90 / 255.0, 200 / 255.0};
constexpr Rgb kWheel{128 / 255.0, 128 / 255.0, 128 / 255.0};
constexpr Rgb kFlag{204 / 255.0, 204 / 255.0, 0};

void set(cairo_t* cr, Rgb c) { cairo_set_source_rgb(cr, c.r, c.g, c.b); }

// gymnasium/envs/classic_control/pendulum.py render(): world [-2.2, 2.2]^2,
// rod of length 1 and width 0.2 from the pivot, theta = 0 pointing up.
void draw_pendulum(cairo_t* cr, const Pendulum& p, double torque, int w, int h) {
  const double scale = std::min(w, h) / 4.4, cx = w / 2.0, cy = h / 2.0;
  const double theta = p.state()[0];
  // Image y points down: the rod's end is at (-sin theta, -cos theta) * length from the pivot.
  const double ex = cx - std::sin(theta) * scale, ey = cy - std::cos(theta) * scale;
  set(cr, kRod);
  cairo_set_line_width(cr, 0.2 * scale);
  cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
  cairo_move_to(cr, cx, cy);
  cairo_line_to(cr, ex, ey);
  cairo_stroke(cr);
  // Torque: an arc around the pivot, its radius growing with |u| (Gymnasium
  // scales its arrow image by |u|/2), counter-clockwise for u > 0.
  if (std::abs(torque) > 1e-6) {
    const double radius = scale * std::abs(torque) / 4.0, span = 1.5 * M_PI;
    const double start = -M_PI / 2 - span / 2, end = start + span;  // centred on the top
    set(cr, kArrow);
    cairo_set_line_width(cr, std::max(2.0, 0.03 * scale));
    cairo_new_path(cr);
    cairo_arc(cr, cx, cy, radius, start, end);
    cairo_stroke(cr);
    // Arrow head at the end the torque turns towards (image angles run clockwise).
    const double tip = torque > 0 ? start : end, dir = torque > 0 ? -1.0 : 1.0;
    const double tx = cx + radius * std::cos(tip), ty = cy + radius * std::sin(tip);
    const double tangent = tip + dir * M_PI / 2, head = std::max(6.0, 0.08 * scale);
    cairo_move_to(cr, tx + head * std::cos(tangent), ty + head * std::sin(tangent));
    cairo_line_to(cr, tx + head * 0.6 * std::cos(tangent + 2.3), ty + head * 0.6 * std::sin(tangent + 2.3));
    cairo_line_to(cr, tx + head * 0.6 * std::cos(tangent - 2.3), ty + head * 0.6 * std::sin(tangent - 2.3));
    cairo_close_path(cr);
    cairo_fill(cr);
  }
  cairo_set_source_rgb(cr, 0, 0, 0);  // the axle
  cairo_arc(cr, cx, cy, 0.05 * scale, 0, 2 * M_PI);
  cairo_fill(cr);
}

// continuous_mountain_car.py render(): the track y = 0.45 sin(3x) + 0.55 over
// [-1.2, 0.6], a 40x20 car raised 10 px, two wheels, the flag at 0.45.
void draw_mountain_car(cairo_t* cr, const MountainCarContinuous& m, int w, int h) {
  const double lo = MountainCarContinuous::kMinPosition, hi = MountainCarContinuous::kMaxPosition;
  // Fit the track (heights 0.1 to 1.0), the 50 px flag and the text line into the frame.
  const double scale = std::min(w / (hi - lo), (h - 90.0) / 0.9);
  const double left = (w - (hi - lo) * scale) / 2, base = h - 15 + 0.1 * scale;
  auto X = [&](double x) { return left + (x - lo) * scale; };
  auto Y = [&](double y) { return base - y * scale; };
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_set_line_width(cr, 2);
  for (int i = 0; i <= 100; ++i) {
    const double x = lo + (hi - lo) * i / 100;
    i == 0 ? cairo_move_to(cr, X(x), Y(MountainCarContinuous::height(x)))
           : cairo_line_to(cr, X(x), Y(MountainCarContinuous::height(x)));
  }
  cairo_stroke(cr);
  // The flag.
  const double fx = X(MountainCarContinuous::kGoalPosition), fy = Y(MountainCarContinuous::height(0.45));
  cairo_move_to(cr, fx, fy);
  cairo_line_to(cr, fx, fy - 50);
  cairo_stroke(cr);
  set(cr, kFlag);
  cairo_move_to(cr, fx, fy - 50);
  cairo_line_to(cr, fx, fy - 40);
  cairo_line_to(cr, fx + 25, fy - 45);
  cairo_close_path(cr);
  cairo_fill(cr);
  // The car, tilted with the track's slope (Gymnasium rotates by cos(3x) rad,
  // an approximation; this is atan of the derivative 1.35 cos(3x)).
  const double pos = m.state()[0];
  const double angle = std::atan(1.35 * std::cos(3 * pos));
  cairo_save(cr);
  cairo_translate(cr, X(pos), Y(MountainCarContinuous::height(pos)));
  cairo_rotate(cr, -angle);
  cairo_translate(cr, 0, -10);  // clearance
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_rectangle(cr, -20, -20, 40, 20);
  cairo_fill(cr);
  set(cr, kWheel);
  for (double wx : {-10.0, 10.0}) {
    cairo_arc(cr, wx, 0, 8, 0, 2 * M_PI);
    cairo_fill(cr);
  }
  cairo_restore(cr);
}

// 256 colours: a 6x6x6 cube, 34 greys, and the exact drawing colours; pixels
// are mapped through a 15-bit lookup table (nearest entry).
class Palette {
 public:
  Palette() {
    for (int r = 0; r < 6; ++r)
      for (int g = 0; g < 6; ++g)
        for (int b = 0; b < 6; ++b) colors_.push_back({GifByteType(r * 51), GifByteType(g * 51), GifByteType(b * 51)});
    for (Rgb c : {kRod, kArrow, kWheel, kFlag})
      colors_.push_back({GifByteType(std::lround(c.r * 255)), GifByteType(std::lround(c.g * 255)),
                         GifByteType(std::lround(c.b * 255))});
    for (int i = 1; colors_.size() < 256; ++i) {
      const auto v = GifByteType(i * 255 / 35);
      colors_.push_back({v, v, v});
    }
    for (int key = 0; key < 32768; ++key) {
      const int r = (key >> 10) * 8 + 4, g = ((key >> 5) & 31) * 8 + 4, b = (key & 31) * 8 + 4;
      int best = 0, best_d = 1 << 30;
      for (int i = 0; i < 256; ++i) {
        const int dr = r - colors_[i].Red, dg = g - colors_[i].Green, db = b - colors_[i].Blue;
        const int d = dr * dr + dg * dg + db * db;
        if (d < best_d) best_d = d, best = i;
      }
      lookup_[key] = static_cast<GifByteType>(best);
    }
  }
  GifByteType index(const std::uint8_t* p) const { return lookup_[(p[0] >> 3) << 10 | (p[1] >> 3) << 5 | p[2] >> 3]; }
  const std::vector<GifColorType>& colors() const { return colors_; }

 private:
  std::vector<GifColorType> colors_;
  std::array<GifByteType, 32768> lookup_{};
};

std::string gif_error(int code) {
  const char* s = GifErrorString(code);
  return s ? s : "unknown giflib error";
}

// Encodes into memory; finish() writes the file whole (run_files.h), or not at all.
class GifWriter final : public AnimationWriter {
 public:
  GifWriter(std::string path, double fps) : path_(std::move(path)), delay_cs_(std::max(1L, std::lround(100.0 / fps))) {
    const auto parent = fs::path(path_).parent_path();
    if (::access(parent.empty() ? "." : parent.c_str(), W_OK) != 0)
      throw Error("cannot write '" + path_ + "': its directory is missing or not writable");
    int err = 0;
    gif_ = EGifOpen(&bytes_, append, &err);
    if (!gif_) throw Error("cannot write '" + path_ + "': " + gif_error(err));
  }
  ~GifWriter() override {
    if (gif_) {
      int err = 0;
      EGifCloseFile(gif_, &err);
    }
  }
  void add(const Image& f) override {
    if (frames_ == 0) {
      width_ = f.width;
      height_ = f.height;
      ColorMapObject* map = GifMakeMapObject(256, palette().colors().data());
      const bool ok = EGifPutScreenDesc(gif_, width_, height_, 8, 0, map) == GIF_OK;
      GifFreeMapObject(map);
      // Loop forever (the NETSCAPE2.0 application extension).
      const GifByteType loop[3] = {1, 0, 0};
      if (!ok || EGifPutExtensionLeader(gif_, APPLICATION_EXT_FUNC_CODE) != GIF_OK ||
          EGifPutExtensionBlock(gif_, 11, "NETSCAPE2.0") != GIF_OK || EGifPutExtensionBlock(gif_, 3, loop) != GIF_OK ||
          EGifPutExtensionTrailer(gif_) != GIF_OK)
        fail();
    }
    if (f.width != width_ || f.height != height_) throw Error("frames of different sizes");
    const GifByteType control[4] = {0, GifByteType(delay_cs_ & 0xff), GifByteType(delay_cs_ >> 8), 0};
    if (EGifPutExtension(gif_, GRAPHICS_EXT_FUNC_CODE, 4, control) != GIF_OK ||
        EGifPutImageDesc(gif_, 0, 0, width_, height_, false, nullptr) != GIF_OK)
      fail();
    std::vector<GifByteType> row(static_cast<std::size_t>(width_));
    for (int y = 0; y < height_; ++y) {
      for (int x = 0; x < width_; ++x) row[x] = palette().index(&f.rgb[(static_cast<std::size_t>(y) * width_ + x) * 3]);
      if (EGifPutLine(gif_, row.data(), width_) != GIF_OK) fail();
    }
    ++frames_;
  }
  void finish() override {
    int err = 0;
    const int rc = EGifCloseFile(gif_, &err);
    gif_ = nullptr;
    if (rc != GIF_OK) throw Error("cannot write '" + path_ + "': " + gif_error(err));
    write_file_atomically(path_, bytes_);
  }

 private:
  static int append(GifFileType* gif, const GifByteType* data, int size) {
    static_cast<std::string*>(gif->UserData)->append(reinterpret_cast<const char*>(data), static_cast<std::size_t>(size));
    return size;
  }
  static const Palette& palette() {
    static const Palette p;
    return p;
  }
  [[noreturn]] void fail() { throw Error("cannot write '" + path_ + "': " + gif_error(gif_->Error)); }
  std::string path_;
  long delay_cs_;
  std::string bytes_;
  GifFileType* gif_ = nullptr;
  int width_ = 0, height_ = 0, frames_ = 0;
};

void write_png(const Image& f, const std::string& path) {
  cairo_surface_t* s = cairo_image_surface_create(CAIRO_FORMAT_RGB24, f.width, f.height);
  unsigned char* data = cairo_image_surface_get_data(s);
  const int stride = cairo_image_surface_get_stride(s);
  for (int y = 0; y < f.height; ++y)
    for (int x = 0; x < f.width; ++x) {
      const std::uint8_t* p = &f.rgb[(static_cast<std::size_t>(y) * f.width + x) * 3];
      auto* q = reinterpret_cast<std::uint32_t*>(data + y * stride) + x;
      *q = 0xff000000u | p[0] << 16 | p[1] << 8 | p[2];
    }
  cairo_surface_mark_dirty(s);
  const cairo_status_t st = cairo_surface_write_to_png(s, path.c_str());
  cairo_surface_destroy(s);
  if (st != CAIRO_STATUS_SUCCESS) throw Error("cannot write '" + path + "': " + cairo_status_to_string(st));
}

class PngDirectoryWriter : public AnimationWriter {
 public:
  explicit PngDirectoryWriter(std::string dir) : dir_(std::move(dir)) {
    std::error_code ec;
    fs::create_directories(dir_, ec);
    if (ec) throw Error("cannot create frame directory '" + dir_ + "': " + ec.message());
    if (::access(dir_.c_str(), W_OK) != 0) throw Error("frame directory '" + dir_ + "' is not writable");
  }
  void add(const Image& f) override { write_png(f, (fs::path(dir_) / fmt::format("frame-{:05d}.png", n_++)).string()); }
  void finish() override {}

 protected:
  std::string dir_;
  int n_ = 0;
};

class Mp4Writer final : public PngDirectoryWriter {
 public:
  Mp4Writer(std::string path, double fps)
      : PngDirectoryWriter((fs::temp_directory_path() / fmt::format("ddpg-frames-{}", ::getpid())).string()),
        path_(std::move(path)),
        fps_(fps) {}
  ~Mp4Writer() override {
    remove_tree(dir_);
  }
  void finish() override {
    ChildProcess ffmpeg({"ffmpeg", "-loglevel", "error", "-y", "-framerate", fmt::format("{}", fps_), "-i",
                         (fs::path(dir_) / "frame-%05d.png").string(), "-pix_fmt", "yuv420p", "-vf",
                         "pad=ceil(iw/2)*2:ceil(ih/2)*2", path_},
                        SpawnOptions{"", false, false, /*stdout_to_stderr=*/true});
    const int code = ffmpeg.wait();
    if (code != 0) throw Error(fmt::format("ffmpeg failed to write '{}' (exit {})", path_, code));
  }

 private:
  std::string path_;
  double fps_;
};

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

}  // namespace

// A MuJoCo task's frame from MuJoCo's renderer, painted into the Cairo surface; false for another env.
bool draw_mujoco_into(cairo_surface_t* surface, const Env& env, int width, int height) {
#ifdef DDPG_HAVE_MUJOCO_RENDER
  std::vector<std::uint8_t> rgb(static_cast<std::size_t>(width) * height * 3);
  if (!draw_mujoco(env, width, height, rgb.data())) return false;
  cairo_surface_flush(surface);
  unsigned char* data = cairo_image_surface_get_data(surface);
  const int stride = cairo_image_surface_get_stride(surface);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const std::uint8_t* p = &rgb[(static_cast<std::size_t>(y) * width + x) * 3];
      reinterpret_cast<std::uint32_t*>(data + y * stride)[x] = 0xff000000u | p[0] << 16 | p[1] << 8 | p[2];
    }
  cairo_surface_mark_dirty(surface);
  return true;
#else
  (void)surface, (void)width, (void)height;
#ifdef DDPG_HAVE_MUJOCO
  if (dynamic_cast<const MujocoEnv*>(&env))
    throw Error("this ddpg draws the MuJoCo tasks only when built with OSMesa (libosmesa6-dev): " + env.spec().id);
#endif
  return false;
#endif
}

Image draw_env(const Env& env, const std::vector<double>& action, const std::string& overlay, int width, int height) {
  cairo_surface_t* surface = cairo_image_surface_create(CAIRO_FORMAT_RGB24, width, height);
  cairo_t* cr = cairo_create(surface);
  cairo_set_source_rgb(cr, 1, 1, 1);
  cairo_paint(cr);
  bool dark_background = false;
  try {
    if (const auto* p = dynamic_cast<const Pendulum*>(&env)) {
      draw_pendulum(cr, *p, action.empty() ? 0.0 : std::clamp(action[0], -2.0, 2.0), width, height);
    } else if (const auto* m = dynamic_cast<const MountainCarContinuous*>(&env)) {
      draw_mountain_car(cr, *m, width, height);
    } else if (draw_mujoco_into(cairo_get_target(cr), env, width, height)) {
      dark_background = true;
    } else {
      throw Error("no renderer for " + env.spec().id);
    }
  } catch (...) {
    cairo_destroy(cr);
    cairo_surface_destroy(surface);
    throw;
  }
  if (!overlay.empty()) {
    if (dark_background) cairo_set_source_rgb(cr, 1, 1, 1);  // MuJoCo's sky is dark
    else cairo_set_source_rgb(cr, 0, 0, 0);
    cairo_select_font_face(cr, "DejaVu Sans", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
    cairo_set_font_size(cr, std::max(9.0, width / 36.0));
    cairo_move_to(cr, 6, 6 + std::max(9.0, width / 36.0));
    cairo_show_text(cr, overlay.c_str());
  }
  cairo_surface_flush(surface);
  Image img;
  img.width = width;
  img.height = height;
  img.rgb.resize(static_cast<std::size_t>(width) * height * 3);
  const unsigned char* data = cairo_image_surface_get_data(surface);
  const int stride = cairo_image_surface_get_stride(surface);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const std::uint32_t px = reinterpret_cast<const std::uint32_t*>(data + y * stride)[x];
      std::uint8_t* q = &img.rgb[(static_cast<std::size_t>(y) * width + x) * 3];
      q[0] = px >> 16 & 0xff;
      q[1] = px >> 8 & 0xff;
      q[2] = px & 0xff;
    }
  cairo_destroy(cr);
  cairo_surface_destroy(surface);
  return img;
}

std::unique_ptr<AnimationWriter> make_animation_writer(const std::string& path, double fps) {
  if (ends_with(path, ".gif")) return std::make_unique<GifWriter>(path, fps);
  if (ends_with(path, ".mp4")) {
    if (find_on_path("ffmpeg").empty())
      throw Error("writing '" + path + "' needs the ffmpeg program (not found); use a .gif or a directory of PNGs");
    const auto parent = fs::path(path).parent_path();
    if (::access(parent.empty() ? "." : parent.c_str(), W_OK) != 0)
      throw Error("cannot write '" + path + "': its directory is missing or not writable");
    return std::make_unique<Mp4Writer>(path, fps);
  }
  return std::make_unique<PngDirectoryWriter>(path);
}

}  // namespace ddpg
