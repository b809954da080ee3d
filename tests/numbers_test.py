"""scripts/check_numbers.py: passes on the tree; fails on a wrong number, a wrong claim, a stale table and a
stale script table planted in copies (the three wrong numbers that issue 39 found among them)."""
import glob
import os
import shlex
import shutil
import subprocess
import sys
import unittest

import harness

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "scripts"))
import check_numbers  # noqa: E402  (made_command: how a script table names the command that made it)


def check(*args, work):
    r = subprocess.run([sys.executable, os.path.join(harness.ARGS.source, "scripts", "check_numbers.py"),
                        "--ddpg", harness.ARGS.ddpg, "--work", work, *args],
                       capture_output=True, text=True, timeout=900)
    return r.returncode, r.stdout.splitlines(), r.stderr


def table_interpreters():
    """The interpreters that the committed script tables' commands start with."""
    found = set()
    for path in glob.glob(os.path.join(harness.ARGS.source, "docs", "study", "*", "*.md")):
        with open(path) as f:
            command = check_numbers.made_command(f.read())
        if command:
            found.add(shlex.split(command)[0])
    return sorted(found)


def imports(python, module):
    try:
        return subprocess.run([python, "-c", f"import {module}"], capture_output=True).returncode == 0
    except FileNotFoundError:
        return False


def planted(name, text, replacements):
    """A copy of a document under its own name with each (old, new) replaced once; old must be there."""
    d = harness.tmp(name)
    os.makedirs(d)
    for old, new in replacements:
        assert old in text, f"the test's anchor is no longer in the document: {old!r}"
        text = text.replace(old, new, 1)
    path = os.path.join(d, "REPRODUCTION.md")
    with open(path, "w") as f:
        f.write(text)
    return path


class CheckNumbers(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        # The script tables are made again by the interpreter their own commands name (/usr/bin/python3), with
        # numpy and scipy; where it lacks them (the GPU machine, 2026-12-25) nothing can be checked: say so.
        missing = [f"{python} has no {module}" for python in table_interpreters() for module in ("numpy", "scipy")
                   if not imports(python, module)]
        if missing:
            raise unittest.SkipTest("; ".join(missing) + ": the script tables cannot be made")
        # One scratch directory: the studies are restored and reported once, then reused by each check.
        cls.work = harness.tmp("work")
        with open(os.path.join(harness.ARGS.source, "REPRODUCTION.md")) as f:
            cls.doc = f.read()

    def test_the_tree_passes(self):
        code, lines, err = check(work=self.work)
        self.assertEqual(code, 0, "\n".join(lines) + err)
        self.assertEqual(lines, [])
        self.assertIn("0 problems", err)

    def test_the_three_wrong_numbers_of_issue_39_and_a_changed_interval_fail(self):
        doc = planted("wrong", self.doc, [
            # the report study's MountainCar OU runs at the goal in training: the records say 6 of 10
            ("6/10 vs 0/10 runs reach the goal in some training episode",
             "5/10 vs 0/10 runs reach the goal in some training episode"),
            # where the median training return passes -400, swapped between the noises
            ("first passes -400 at episode 17 with OU and 13 with Gauss",
             "first passes -400 at episode 13 with OU and 18 with Gauss"),
            # a median the study never had
            ("end at a median of -256.9 (OU)", "end at a median of -266.0 (OU)"),
            # one end of an interval, in a table
            ("| Pendulum-v1, OU | 300 | -263.4 [-285.7, -246.2]", "| Pendulum-v1, OU | 300 | -263.4 [-285.7, -241.2]"),
        ])
        code, lines, _ = check("--doc", doc, work=self.work)
        self.assertEqual(code, 1)
        text = "\n".join(lines)
        self.assertIn('"5/10 vs 0/10 runs reach the goal in some training episode" says 5', text)
        self.assertIn("has 6", text)
        self.assertIn("at episode 13 with OU\" says 13", text)
        self.assertIn("has 17", text)
        self.assertIn("-266.0 is in none of its records", text)
        self.assertIn("-241.2 is in none of its records", text)
        # the claim of Gauss's 0/10 is on the changed line: it says its text is gone (a stale claim fails too)
        self.assertIn('"6/10 vs {}/10 runs reach the goal in some training episode" is not in REPRODUCTION.md', text)
        self.assertIn('"end at a median of -266.0 (OU) and" says -266.0', text)
        self.assertEqual(len(lines), 7, text)

    def test_a_number_from_elsewhere_needs_its_source(self):
        doc = planted("elsewhere", self.doc, [("<!-- elsewhere: RL Baselines3 Zoo, benchmark.md of DLR-RM/rl-baselines3-zoo "
                                               "at commit 0088472b (ddpg rows", "<!-- dropped (ddpg rows")])
        code, lines, _ = check("--doc", doc, work=self.work)
        self.assertEqual(code, 1)
        self.assertTrue(any('"Point by point": -152.1 is in none of its records' in l for l in lines), lines)
        self.assertTrue(any('"Point by point": 93.51 is in none' in l for l in lines), lines)

    def test_a_stale_table_and_a_stale_script_table_fail(self):
        studies = harness.tmp("studies")
        shutil.copytree(os.path.join(harness.ARGS.source, "docs", "study", "report"), os.path.join(studies, "report"))
        for name, old, new in (("stats.csv", "-263.38531187243564", "-263.48531187243564"), ("curves.md", "| 17 (yes) |", "| 13 (yes) |")):
            path = os.path.join(studies, "report", name)
            with open(path) as f:
                text = f.read()
            self.assertIn(old, text)
            with open(path, "w") as f:
                f.write(text.replace(old, new, 1))
        empty = planted("empty", "# nothing\n", [])
        code, lines, _ = check("--studies", studies, "--doc", empty, "--claims", os.path.join(studies, "none.toml"),
                               work=harness.tmp("work_stale"))
        self.assertEqual(code, 1)
        text = "\n".join(lines)
        self.assertIn("docs/study/report/stats.csv differs from its records' report", text)
        self.assertIn("docs/study/report/curves.md differs from what its command makes of the records", text)
        self.assertEqual(len(lines), 2, text)


if __name__ == "__main__":
    unittest.main(argv=harness.parse_args())
