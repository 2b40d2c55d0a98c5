"""The examples in examples/ run as documented."""

from __future__ import annotations

import subprocess
import sys

from tests.conftest import ROOT


def test_gym_exam_policy_example_reaches_B():
    proc = subprocess.run([sys.executable, "examples/gym_exam_policy.py"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "at B at rest" in proc.stdout
