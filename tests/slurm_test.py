"""`ddpg study --launcher slurm` on a real one-node Slurm (scripts/slurm_local.sh): the same bytes as
the local launcher, a task requeued mid-run resuming to them, a task warned of its time limit
(USR1, sent with scancel as Slurm's --signal would) checkpointing, requeueing itself and finishing,
a cancelled array resubmitted for its unfinished runs only, and one-line errors. One local study is
the reference of every case. Every wait is bounded and, when it gives up, prints the queue, the job
and the task's log. Uses the cluster SLURM_CONF names, else starts one of its own (as root) and stops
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
episodes = 12
warmup_episodes = 1
checkpoint_every = 1
test_every = 4
test_episodes = 2
[[grid]]
noise = {noises}
[success_threshold]
"Pendulum-v1" = -200
"""
WAIT = 150  # seconds for any one wait: runs of a few seconds each, and a requeue's start forced at once


def read(path):
    with open(path) as f:
        return f.read()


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


def run_of(out, arm="Pendulum-v1_ou", seed=1):
    return os.path.join(out, "runs", arm, f"seed{seed}")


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
        # The one local reference: every case's Slurm runs must end in these bytes.
        cls.spec = write(harness.tmp("study.toml"), STUDY.format(name="s", noises='["ou", "gauss"]'))
        cls.local = harness.tmp("local")
        harness.ddpg("study", "--config", cls.spec, "--out", cls.local, "-j", "2", "--no-figures", check=True)
        cls.reference = run_files(cls.local)

    @classmethod
    def tearDownClass(cls):
        if cls.started:
            subprocess.run(["bash", os.path.join(harness.ARGS.source, "scripts", "slurm_local.sh"), "stop", cls.started])

    def submit(self, out, *extra):
        r = harness.ddpg("study", "--config", self.spec, "--out", out, "--launcher", "slurm", *extra, check=True)
        m = re.search(r"submitted Slurm job (\d+)", r.stdout)
        self.assertIsNotNone(m, r.stdout)
        self.assertIn("ddpg study status " + out, r.stdout)
        return m.group(1)

    def tasks(self, job):
        """{array index: [state, reason]} of the job's tasks still in the queue."""
        r = subprocess.run(["squeue", "-h", "-r", "-j", job, "-o", "%K %T %r"], capture_output=True, text=True)
        return {line.split()[0]: line.split()[1:] for line in r.stdout.splitlines() if line.strip()}

    def queue_state(self, job, out):
        """What Slurm and the task logs say, for a wait that gives up."""
        text = []
        for cmd in (["squeue", "-r", "-j", job, "-o", "%i %T %r %M %S"], ["scontrol", "show", "job", job],
                    ["sinfo", "-N", "-l"]):
            r = subprocess.run(cmd, capture_output=True, text=True)
            text.append("$ " + " ".join(cmd) + "\n" + r.stdout + r.stderr)
        logs = os.path.join(out, "logs")
        for name in sorted(os.listdir(logs)) if os.path.isdir(logs) else []:
            if name.startswith(f"slurm-{job}_"):
                with open(os.path.join(logs, name)) as f:
                    text.append(f"--- {name} (last 15 lines)\n" + "".join(f.readlines()[-15:]))
        return "\n".join(text)

    def wait(self, job, out, until=None, finished=None, what="the job to leave the queue"):
        """Until the job has left the queue (or `until()` holds), at most WAIT seconds. A requeued task
        waits 2 minutes for its BeginTime; the test lets it start at once (scontrol update StartTime=now)."""
        t0 = time.time()
        while True:
            tasks = self.tasks(job)
            # A task between its exit and its requeue is briefly out of the queue: `finished` tells that apart.
            if (until and until()) or (until is None and not tasks and (finished is None or finished())):
                return
            for task, (state, *reason) in tasks.items():
                if state == "PENDING" and reason and reason[0] == "BeginTime":
                    subprocess.run(["scontrol", "update", f"JobId={job}_{task}", "StartTime=now"], capture_output=True)
            if time.time() - t0 > WAIT:
                self.fail(f"gave up after {WAIT} s waiting for {what} (job {job}):\n" + self.queue_state(job, out))
            time.sleep(0.3)

    def first_checkpoint(self, out):
        d = os.path.join(run_of(out), "checkpoints")
        return lambda: os.path.isdir(d) and any(f.endswith(".json") for f in os.listdir(d))

    def test_same_bytes_as_local_and_a_requeued_task_resumes_to_them(self):
        out = harness.tmp("requeued")
        job = self.submit(out)
        self.wait(job, out, until=self.first_checkpoint(out), what="task 0's first checkpoint")
        self.assertIn("0", self.tasks(job), "task 0 ended before it could be requeued")
        subprocess.run(["scontrol", "requeue", f"{job}_0"], check=True)
        status = harness.ddpg("study", "status", out, check=True).stdout
        self.assertIn(f"(Slurm job {job})", status)
        self.wait(job, out)
        log = read(os.path.join(out, "logs", f"slurm-{job}_0.out"))
        self.assertIn("attempt 2", log)
        self.assertIn("ddpg: resuming", log)
        self.assertEqual(run_files(out), self.reference)
        status = harness.ddpg("study", "status", out, check=True).stdout
        self.assertIn("| all | 4 | 4 | 0 | 0 | 0 |", status)
        report = harness.ddpg("study", "report", out, "--no-figures", check=True).stdout
        self.assertIn("Pendulum-v1_gauss", report)

    def test_a_task_warned_of_its_time_limit_checkpoints_requeues_and_finishes(self):
        out = harness.tmp("warned")
        # Slurm sends USR1 to the batch script N s before --time runs out (#SBATCH --signal=B:USR1@N). The
        # limit here is far away; the test sends that same signal itself, to a run that is mid-way.
        job = self.submit(out, "--time", "00:20:00", "--checkpoint-before", "90")
        script = read(os.path.join(out, "slurm", "study.sbatch"))
        self.assertIn("#SBATCH --signal=B:USR1@90\n", script)
        self.assertIn("#SBATCH --time=00:20:00\n", script)
        summary = os.path.join(run_of(out), "summary.json")
        self.wait(job, out, until=self.first_checkpoint(out), what="task 0's first checkpoint")
        self.assertFalse(os.path.exists(summary), "task 0 finished before the warning could reach it")
        # scancel delivers the signal, then may answer "Job can not be altered now, try again later" and retry
        # for minutes while the task requeues itself in answer to it: its exit status says nothing, the log does.
        try:
            subprocess.run(["scancel", "--signal=USR1", "--batch", f"{job}_0"], capture_output=True, timeout=10)
        except subprocess.TimeoutExpired:
            pass
        self.wait(job, out, finished=lambda: os.path.exists(summary))
        log = read(os.path.join(out, "logs", f"slurm-{job}_0.out"))
        self.assertIn("checkpointed at the time-limit warning (SIGUSR1)", log)
        self.assertIn("requeueing", log)
        self.assertIn("attempt 2", log)
        self.assertIn("ddpg: resuming", log)
        self.assertEqual(run_files(out), self.reference)

    def test_a_cancelled_array_resubmits_only_its_unfinished_runs(self):
        out = harness.tmp("cancelled")
        job = self.submit(out, "--max-parallel", "1")
        self.wait(job, out, until=lambda: os.path.exists(os.path.join(run_of(out), "summary.json")),
                  what="the first run to finish")
        subprocess.run(["scancel", job], check=True)
        self.wait(job, out)
        finished = [d for d in ("Pendulum-v1_ou/seed1", "Pendulum-v1_ou/seed2", "Pendulum-v1_gauss/seed1",
                                "Pendulum-v1_gauss/seed2") if os.path.exists(os.path.join(out, "runs", d, "summary.json"))]
        self.assertTrue(0 < len(finished) < 4, finished)
        second = self.submit(out)
        tasks = read(os.path.join(out, "slurm", "tasks.toml"))
        self.assertEqual(tasks.count("[[task]]"), 4 - len(finished))
        for d in finished:
            self.assertNotIn(f"'runs/{d}'", tasks)
        self.wait(second, out)
        self.assertEqual(run_files(out), self.reference)
        self.assertEqual(read(os.path.join(out, "slurm", "jobs")).split(), [job, second])

    def test_bad_input_is_one_line(self):
        cases = [
            (["--launcher", "pbs"], "neither local nor slurm", None),
            (["--launcher", "slurm", "--partition", "nosuchpartition"], "sbatch refused the job: ", None),
            (["--launcher", "slurm"], "no sbatch on PATH", {"PATH": "/nonexistent"}),
        ]
        for args, needle, env in cases:
            out = harness.tmp("bad")
            r = harness.ddpg("study", "--config", self.spec, "--out", out, *args,
                             env=dict(os.environ, **env) if env else None)
            self.assertEqual(r.returncode, 2, (args, r.stdout, r.stderr))
            self.assertIn(needle, r.stderr)
            self.assertEqual(len(r.stderr.strip().splitlines()), 1, r.stderr)
        # A directory of another study.
        other = write(harness.tmp("other.toml"), STUDY.format(name="other", noises='"ou"'))
        r = harness.ddpg("study", "--config", other, "--out", self.local, "--launcher", "slurm")
        self.assertEqual(r.returncode, 2)
        self.assertIn("was started by the study 's', not 'other'", r.stderr)


if __name__ == "__main__":
    harness.main()
