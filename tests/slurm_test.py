"""`ddpg study --launcher slurm` on a real one-node Slurm (scripts/slurm_local.sh): the same bytes as
the local launcher, a task requeued mid-run resuming to them, a task at its time limit checkpointing,
requeueing itself and finishing, a cancelled array resubmitted for its unfinished runs only, and
one-line errors. Uses the cluster SLURM_CONF names, else starts one of its own (as root) and stops
only that. Without Slurm it skips, unless DDPG_REQUIRE_SLURM=1 (.ci/run sets it)."""
import os
import re
import shutil
import subprocess
import time
import unittest

import harness

STUDY = """
name = "{name}"
seeds = [1, 2]
[set]
env = "Pendulum-v1"
episodes = {episodes}
warmup_episodes = 1
checkpoint_every = 1
test_every = 4
test_episodes = 2
[[grid]]
noise = {noises}
[success_threshold]
"Pendulum-v1" = -200
"""


def write(path, text):
    with open(path, "w") as f:
        f.write(text)
    return path


def run_files(study_dir):
    """Every run's files as bytes, without what differs between any two runs (wall times, logs)."""
    out = {}
    runs = os.path.join(study_dir, "runs")
    for arm in sorted(os.listdir(runs)):
        for seed in sorted(os.listdir(os.path.join(runs, arm))):
            d = os.path.join(runs, arm, seed)
            with open(os.path.join(d, "episodes.csv")) as f:
                out[(arm, seed, "episodes.csv")] = [",".join(l.split(",")[:9]) for l in f.read().splitlines()]
            for name in ("eval.csv", "agent.pt", "actor.pt", "config.toml"):
                with open(os.path.join(d, name), "rb") as f:
                    out[(arm, seed, name)] = f.read()
    return out


class Slurm(unittest.TestCase):
    started = None

    @classmethod
    def setUpClass(cls):
        if not os.environ.get("SLURM_CONF"):
            have = all(shutil.which(p) for p in ("slurmctld", "slurmd", "munged", "sbatch"))
            if not have or os.geteuid() != 0:
                if os.environ.get("DDPG_REQUIRE_SLURM") == "1":
                    raise AssertionError("Slurm is required (DDPG_REQUIRE_SLURM=1) but cannot be started here")
                raise unittest.SkipTest("no Slurm here (slurmctld, slurmd, munge; as root)")
            cls.started = harness.tmp("cluster")
            r = subprocess.run(["bash", os.path.join(harness.ARGS.source, "scripts", "slurm_local.sh"), "start",
                                cls.started], capture_output=True, text=True)
            if r.returncode != 0:
                raise AssertionError("slurm_local.sh start failed:\n" + r.stdout + r.stderr)
            os.environ["SLURM_CONF"] = os.path.join(cls.started, "slurm.conf")

    @classmethod
    def tearDownClass(cls):
        if cls.started:
            subprocess.run(["bash", os.path.join(harness.ARGS.source, "scripts", "slurm_local.sh"), "stop", cls.started])

    def submit(self, spec, out, *extra):
        r = harness.ddpg("study", "--config", spec, "--out", out, "--launcher", "slurm", *extra, check=True)
        m = re.search(r"submitted Slurm job (\d+)", r.stdout)
        self.assertIsNotNone(m, r.stdout)
        self.assertIn("ddpg study status " + out, r.stdout)
        return m.group(1)

    def tasks(self, job):
        """{array index: state} of the job's tasks still in the queue."""
        r = subprocess.run(["squeue", "-h", "-r", "-j", job, "-o", "%K %T %r"], capture_output=True, text=True)
        return {line.split()[0]: line.split()[1:] for line in r.stdout.splitlines() if line.strip()}

    def wait(self, job, timeout=150, until=None, finished=None):
        """Until the job has left the queue (or `until()` holds). A requeued task waits 2 minutes for its
        BeginTime; the test lets it start at once (scontrol update StartTime=now)."""
        t0 = time.time()
        while True:
            tasks = self.tasks(job)
            # A task between its exit and its requeue is briefly out of the queue: `finished` tells that apart.
            if (not tasks and (finished is None or finished())) or (until and until()):
                return
            for task, (state, *reason) in tasks.items():
                if state == "PENDING" and reason and reason[0] == "BeginTime":
                    subprocess.run(["scontrol", "update", f"JobId={job}_{task}", "StartTime=now"], capture_output=True)
            self.assertLess(time.time() - t0, timeout, f"job {job} still queued: {tasks}")
            time.sleep(0.5)

    def test_same_bytes_as_local_and_a_requeued_task_resumes_to_them(self):
        spec = write(harness.tmp("s1.toml"), STUDY.format(name="s1", episodes=12, noises='["ou", "gauss"]'))
        local = harness.tmp("s1-local")
        harness.ddpg("study", "--config", spec, "--out", local, "-j", "2", "--no-figures", check=True)
        out = harness.tmp("s1-slurm")
        job = self.submit(spec, out)
        first = os.path.join(out, "runs", "Pendulum-v1_ou", "seed1", "checkpoints")
        self.wait(job, until=lambda: os.path.isdir(first) and any(f.endswith(".json") for f in os.listdir(first)))
        self.assertIn("0", self.tasks(job), "task 0 ended before it could be requeued")
        subprocess.run(["scontrol", "requeue", f"{job}_0"], check=True)
        status = harness.ddpg("study", "status", out, check=True).stdout
        self.assertIn(f"(Slurm job {job})", status)
        self.wait(job)
        log = open(os.path.join(out, "logs", f"slurm-{job}_0.out")).read()
        self.assertIn("attempt 2", log)
        self.assertIn("ddpg: resuming", log)
        self.assertEqual(run_files(out), run_files(local))
        status = harness.ddpg("study", "status", out, check=True).stdout
        self.assertIn("| all | 4 | 4 | 0 | 0 | 0 |", status)
        report = harness.ddpg("study", "report", out, "--no-figures", check=True).stdout
        self.assertIn("Pendulum-v1_gauss", report)

    def test_a_task_at_its_time_limit_checkpoints_requeues_and_finishes(self):
        spec = write(harness.tmp("s2.toml"), STUDY.format(name="s2", episodes=200, noises='"ou"').replace(
            "seeds = [1, 2]", "seeds = [3]"))
        local = harness.tmp("s2-local")
        p = subprocess.Popen([harness.ARGS.ddpg, "study", "--config", spec, "--out", local, "--no-figures"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        out = harness.tmp("s2-slurm")
        # A minute per attempt, the warning 55 s before its end: the run (~45 s of work) is warned mid-way.
        job = self.submit(spec, out, "--time", "00:01:00", "--checkpoint-before", "55")
        summary = os.path.join(out, "runs", "Pendulum-v1_ou", "seed3", "summary.json")
        self.wait(job, timeout=600, finished=lambda: os.path.exists(summary))
        self.assertEqual(p.wait(timeout=300), 0)
        log = open(os.path.join(out, "logs", f"slurm-{job}_0.out")).read()
        self.assertIn("checkpointed at the time-limit warning (SIGUSR1)", log)
        self.assertIn("requeueing", log)
        self.assertIn("attempt 2", log)
        self.assertEqual(run_files(out), run_files(local))

    def test_a_cancelled_array_resubmits_only_its_unfinished_runs(self):
        spec = write(harness.tmp("s3.toml"), STUDY.format(name="s3", episodes=8, noises='["ou", "gauss"]'))
        out = harness.tmp("s3-slurm")
        job = self.submit(spec, out, "--max-parallel", "1")
        done = lambda: os.path.exists(os.path.join(out, "runs", "Pendulum-v1_ou", "seed1", "summary.json"))
        self.wait(job, until=done)
        subprocess.run(["scancel", job], check=True)
        self.wait(job)
        finished = [d for d in ("Pendulum-v1_ou/seed1", "Pendulum-v1_ou/seed2", "Pendulum-v1_gauss/seed1",
                                "Pendulum-v1_gauss/seed2") if os.path.exists(os.path.join(out, "runs", d, "summary.json"))]
        self.assertTrue(0 < len(finished) < 4, finished)
        second = self.submit(spec, out)
        tasks = open(os.path.join(out, "slurm", "tasks.toml")).read()
        self.assertEqual(tasks.count("[[task]]"), 4 - len(finished))
        for d in finished:
            self.assertNotIn(f"'runs/{d}'", tasks)
        self.wait(second)
        local = harness.tmp("s3-local")
        harness.ddpg("study", "--config", spec, "--out", local, "-j", "2", "--no-figures", check=True)
        self.assertEqual(run_files(out), run_files(local))
        self.assertEqual(open(os.path.join(out, "slurm", "jobs")).read().split(), [job, second])

    def test_bad_input_is_one_line(self):
        spec = write(harness.tmp("s4.toml"), STUDY.format(name="s4", episodes=2, noises='"ou"'))
        cases = [
            (["--launcher", "pbs"], "neither local nor slurm", None),
            (["--launcher", "slurm", "--partition", "nosuchpartition"], "sbatch refused the job: ", None),
            (["--launcher", "slurm"], "no sbatch on PATH", {"PATH": "/nonexistent"}),
        ]
        for args, needle, env in cases:
            out = harness.tmp("s4")
            r = harness.ddpg("study", "--config", spec, "--out", out, *args,
                             env=dict(os.environ, **env) if env else None)
            self.assertEqual(r.returncode, 2, (args, r.stdout, r.stderr))
            self.assertIn(needle, r.stderr)
            self.assertEqual(len(r.stderr.strip().splitlines()), 1, r.stderr)
        # A directory of another study.
        other = write(harness.tmp("s5.toml"), STUDY.format(name="s5", episodes=2, noises='"ou"'))
        out = harness.tmp("s4-other")
        harness.ddpg("study", "--config", spec, "--out", out, "--no-figures", check=True)
        r = harness.ddpg("study", "--config", other, "--out", out, "--launcher", "slurm")
        self.assertEqual(r.returncode, 2)
        self.assertIn("was started by the study 's4', not 's5'", r.stderr)


if __name__ == "__main__":
    harness.main()
