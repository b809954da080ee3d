"""`ddpg render` output, decoded with Debian's python3-pil: size, frame count,
motion between frames, the rod where a known state puts it, the MuJoCo tasks
through MuJoCo's renderer, clear errors."""
import os
import unittest

from PIL import Image, ImageChops

import harness

ROD = (204, 77, 77)


def close(pixel, color, tol=40):
    return all(abs(a - b) <= tol for a, b in zip(pixel[:3], color))


class Render(unittest.TestCase):
    def render(self, *args, check=True):
        return harness.ddpg("render", *args, check=check)

    def skip_unless_mujoco_is_drawn(self):
        if "the MuJoCo tasks by MuJoCo's renderer" not in harness.ddpg("--version", check=True).stdout:
            self.skipTest("this ddpg was built without MuJoCo or OSMesa")

    def test_gif_size_frames_and_motion(self):
        out = os.path.join(harness.ARGS.tmp, "random.gif")
        self.render("--random", "--env", "Pendulum-v1", "--seed", "3", "--width", "160", "--height", "120", "--out", out)
        im = Image.open(out)
        self.assertEqual(im.size, (160, 120))
        self.assertEqual(im.n_frames, 201)  # the start + 200 steps
        frames = []
        for i in (10, 11, 12, 13):
            im.seek(i)
            frames.append(im.convert("RGB"))
        for a, b in zip(frames, frames[1:]):
            self.assertIsNotNone(ImageChops.difference(a, b).getbbox(), "consecutive frames are identical")

    def test_known_states_put_the_rod_where_it_must_be(self):
        w = h = 200
        scale = w / 4.4  # Gymnasium's: the world spans [-2.2, 2.2]
        for state, rod_at, empty_at in [("0,0", (w / 2, h / 2 - 0.6 * scale), (w / 2, h / 2 + 0.6 * scale)),
                                        ("3.14159265,0", (w / 2, h / 2 + 0.6 * scale), (w / 2, h / 2 - 0.6 * scale)),
                                        ("1.57079633,0", (w / 2 - 0.6 * scale, h / 2), (w / 2 + 0.6 * scale, h / 2))]:
            with self.subTest(state=state):
                out = harness.tmp("frames_" + state.replace(",", "_").replace(".", ""))
                self.render("--random", "--env", "Pendulum-v1", f"--state={state}", "--width", str(w), "--height", str(h),
                            "--every", "500", "--out", out)
                frame = Image.open(os.path.join(out, "frame-00000.png")).convert("RGB")
                self.assertTrue(close(frame.getpixel(tuple(map(int, rod_at))), ROD), f"no rod at {rod_at}")
                self.assertTrue(close(frame.getpixel(tuple(map(int, empty_at))), (255, 255, 255), 5),
                                f"not background at {empty_at}")

    def test_mountain_car(self):
        out = os.path.join(harness.ARGS.tmp, "mc.gif")
        self.render("--random", "--env", "MountainCarContinuous-v0", "--every", "50", "--width", "100", "--height", "80",
                    "--out", out)
        im = Image.open(out)
        self.assertEqual(im.size, (100, 80))
        self.assertGreaterEqual(im.n_frames, 2)

    def test_mujoco_tasks_through_mujocos_renderer(self):
        self.skip_unless_mujoco_is_drawn()
        out = harness.tmp("cheetah")
        self.render("--random", "--env", "HalfCheetah-v4", "--seed", "0", "--every", "250", "--width", "160",
                    "--height", "120", "--out", out)
        names = sorted(os.listdir(out))
        self.assertEqual(len(names), 5)  # the start and steps 250, 500, 750, 1000
        frames = [Image.open(os.path.join(out, n)).convert("RGB") for n in names]
        for frame in frames:
            self.assertEqual(frame.size, (160, 120))
            # The cheetah's brown body ("self" material, rgba .7 .5 .3), kept near the middle by the track camera.
            body = [(x, y) for y in range(120) for x in range(160)
                    for r, g, b in [frame.getpixel((x, y))] if r > g > b and r - b > 40]
            self.assertGreater(len(body), 100, "no cheetah in the frame")
            self.assertLess(abs(sum(x for x, _ in body) / len(body) - 80), 30, "the camera does not follow the body")
        for a, b in zip(frames, frames[1:]):
            self.assertIsNotNone(ImageChops.difference(a, b).getbbox(), "the cheetah did not move")
        again = harness.tmp("cheetah_again")
        self.render("--random", "--env", "HalfCheetah-v4", "--seed", "0", "--every", "250", "--width", "160",
                    "--height", "120", "--out", again)
        for n in names:  # same seed, same frames
            with open(os.path.join(out, n), "rb") as f, open(os.path.join(again, n), "rb") as g:
                self.assertEqual(f.read(), g.read(), n)
        for env in ("Hopper-v4", "Walker2d-v4", "InvertedPendulum-v4", "Reacher-v4", "Humanoid-v4", "Pusher-v4"):
            with self.subTest(env=env):
                gif = os.path.join(harness.ARGS.tmp, env + ".gif")
                self.render("--random", "--env", env, "--every", "20", "--width", "64", "--height", "48", "--out", gif)
                im = Image.open(gif)
                self.assertEqual(im.size, (64, 48))
                self.assertGreater(len(set(im.convert("RGB").getdata())), 20, "a blank frame")

    def test_pusher_is_seen_from_its_viewer_setup_distance(self):
        self.skip_unless_mujoco_is_drawn()
        out = harness.tmp("pusher")
        self.render("--random", "--env", "Pusher-v4", "--seed", "0", "--every", "100", "--width", "160",
                    "--height", "160", "--out", out)
        frame = Image.open(os.path.join(out, sorted(os.listdir(out))[0])).convert("RGB")
        pixels = list(frame.getdata())
        # Gymnasium's viewer_setup puts the free camera 4.0 from the geoms' median: the table small, black
        # around it, the red goal (rgba 1 0 0) a few pixels. Measured at 160x160: 82% black and 27 red pixels;
        # at the model's extent 49% and 108; MuJoCo's default free camera 29% and 166.
        black = sum(1 for r, g, b in pixels if r + g + b < 30)
        red = sum(1 for r, g, b in pixels if r > 120 and g < 60 and b < 60)
        self.assertGreater(black / len(pixels), 0.7, "the camera is not pulled back to distance 4")
        self.assertGreater(red, 5, "no goal in the frame")
        self.assertLess(red, 60, "the goal is drawn too large for distance 4")

    def test_policy_rollout_and_train_render_every(self):
        run = harness.tmp("run")
        harness.ddpg("train", "--set", "episodes=2", "--set", "test_episodes=1", "--set", "test_every=1",
                     "--render-every", "1", "--out", run, check=True)
        self.assertEqual(sorted(os.listdir(os.path.join(run, "renders"))), ["episode-00001.gif", "episode-00002.gif"])
        self.assertEqual(Image.open(os.path.join(run, "renders", "episode-00002.gif")).n_frames, 201)
        out = os.path.join(harness.ARGS.tmp, "policy.gif")
        r = self.render("--policy", os.path.join(run, "actor.pt"), "--width", "64", "--height", "64", "--out", out)
        self.assertIn("wrote", r.stdout)
        self.assertEqual(Image.open(out).size, (64, 64))

    def test_errors(self):
        r = self.render("--policy", "/nonexistent/actor.pt", "--out", os.path.join(harness.ARGS.tmp, "x.gif"), check=False)
        self.assertEqual(r.returncode, 1)
        self.assertIn("does not exist", r.stderr)
        r = self.render("--random", "--out", "/proc/nope/x.gif", check=False)
        self.assertEqual(r.returncode, 1)
        self.assertIn("cannot write '/proc/nope/x.gif'", r.stderr)
        r = self.render("--out", os.path.join(harness.ARGS.tmp, "y.gif"), check=False)
        self.assertEqual(r.returncode, 2)
        self.assertIn("--policy", r.stderr)


if __name__ == "__main__":
    harness.main()
