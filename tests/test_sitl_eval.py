"""The unattended evaluation against a real SITL (``pytest -m sitl``): each test runs
``sepassured sitl-eval`` for one encounter of issue 9's set and holds the report to its
"done when" figures. They run only when an environment variable names a built SITL
(``SEPASSURED_SITL_ARDUPILOT``: ``build/sitl/bin/arduplane``; ``SEPASSURED_SITL_PX4``:
``build/px4_sitl_default/bin/px4``) and skip otherwise, so CI stays green without one.
Each takes 5-10 minutes of real time; run them one at a time (they each start a SITL,
in a network namespace of their own when run as root).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sepassured.sitleval.autopilots import SITL_ENV

pytestmark = pytest.mark.sitl

SCENARIOS = Path(__file__).resolve().parent.parent / "sitl" / "scenarios"
RUNS = [
    ("ardupilot", "sitl_head_on", None),
    ("ardupilot", "sitl_crossing", None),
    ("ardupilot", "sitl_two_intruders", None),
    ("ardupilot", "sitl_head_on", "8@90"),
    ("px4", "sitl_head_on", None),
    ("px4", "sitl_crossing", None),
    ("px4", "sitl_two_intruders", None),
]
"""Issue 9's set: three encounters on each autopilot, and ArduPlane in an 8 m/s crosswind
(from the east, across the northbound leg)."""


@pytest.mark.timeout(1800)
@pytest.mark.parametrize("flavour,scenario,wind", RUNS)
def test_sitl_encounter(flavour: str, scenario: str, wind: str | None, tmp_path: Path) -> None:
    binary = os.environ.get(SITL_ENV[flavour])
    if not binary:
        pytest.skip(f"{SITL_ENV[flavour]} does not name a built {flavour} SITL")
    out = tmp_path / "report.json"
    cmd = [sys.executable, "-m", "sepassured", "sitl-eval", "--autopilot", flavour,
           "--sitl", binary, "--scenario", str(SCENARIOS / f"{scenario}.yaml"),
           "--json", str(out), "--keep-logs", str(tmp_path / "run")]  # fmt: skip
    if wind:
        cmd += ["--wind", wind]
    if os.geteuid() != 0:
        cmd.append("--no-netns")  # namespaces need root; then nothing else may use the ports
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=1700)
    assert out.exists(), r.stderr[-3000:]
    doc = json.loads(out.read_text())
    assert "encounter over" in doc["phases"], r.stderr[-3000:]
    failed = [name for name, ok in doc["checks"].items() if not ok]
    assert not failed, f"{failed}\n{r.stdout}"
    assert r.returncode == 0, r.stdout
