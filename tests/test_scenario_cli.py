"""Scenario files and the plan CLI: contract JSON, exit codes, and clear bad-input errors."""

from __future__ import annotations

import itertools
import json
import math
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml
from oracle import min_ratio

from sepassured.cli import main
from sepassured.scenario import bundled_scenario_path

TABLE1 = bundled_scenario_path("paper_table1")


Doc = dict[str, Any]
"""A scenario file as YAML loads it."""


def _base() -> Doc:
    doc: Doc = yaml.safe_load(TABLE1.read_text())
    return doc


def _write(tmp_path: Path, doc: Doc | str, name: str = "s.yaml") -> Path:
    p = tmp_path / name
    p.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc))
    return p


@pytest.mark.fast
def test_plan_json_contract_and_safety(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "plan.json"
    png = tmp_path / "plan.png"
    assert main(["plan", str(TABLE1), "--json", str(out), "--plot", str(png)]) == 0
    doc = json.loads(out.read_text())
    for key in (
        "scenario",
        "units",
        "status",
        "chosen",
        "path_length",
        "nodes",
        "candidates",
        "timing_ms",
    ):
        assert key in doc
    assert doc["scenario"] == "paper-table1"
    assert doc["units"]["length"] == "ft" and doc["units"]["time"] == "s"
    assert doc["status"] == "ok"
    assert len(doc["candidates"]) == 9
    assert {c["heuristic"] for c in doc["candidates"]} == {
        "horizontal-straight",
        "horizontal-right",
        "horizontal-left",
        "horizontal-gap-right",
        "horizontal-gap-left",
        "vertical-above",
        "vertical-below",
        "vertical-gap-above",
        "vertical-gap-below",
    }
    for c in doc["candidates"]:
        assert set(c) >= {"heuristic", "axis", "status", "path_length", "solve_ms", "reason"}
    assert set(doc["timing_ms"]) == {"total", "solve"}
    nodes = doc["nodes"]
    assert nodes[0] == {"t": 0.0, "x": 0.0, "y": 0.0, "z": 8200.0}
    assert nodes[-1]["y"] == pytest.approx(91141) and nodes[-1]["z"] == pytest.approx(8200)
    length = sum(
        math.dist((a["x"], a["y"], a["z"]), (b["x"], b["y"], b["z"]))
        for a, b in itertools.pairwise(nodes)
    )
    assert length == pytest.approx(doc["path_length"], abs=0.05)
    # the JSON alone (in ft, kt, ft/min as the file states) is safe at every instant
    sc = _base()
    kt_fts = 1852 / 3600 / 0.3048
    intr = [
        (
            i["position"],
            [i["velocity"][0] * kt_fts, i["velocity"][1] * kt_fts, i["velocity"][2] / 60],
            0.0,
        )
        for i in sc["intruders"]
    ]
    ratio, _, _ = min_ratio([(n["t"], n["x"], n["y"], n["z"]) for n in nodes], intr, 4000, 500)
    assert ratio >= 1.0 - 1e-6
    assert png.stat().st_size > 10_000
    assert "vertical-gap-above" in capsys.readouterr().out


@pytest.mark.fast
def test_rotated_scenario_frame_round_trips(tmp_path: Path) -> None:
    """A file whose path does not lie on +y is planned in the path frame and reported
    back in its own frame."""
    doc = _base()
    doc["ownship"]["end"] = [91141 * math.sin(0.5), 91141 * math.cos(0.5), 8200]
    for i in doc["intruders"]:
        x, y, z = i["position"]
        i["position"] = [
            x * math.cos(0.5) + y * math.sin(0.5),
            -x * math.sin(0.5) + y * math.cos(0.5),
            z,
        ]
        vx, vy, vz = i["velocity"]
        i["velocity"] = [
            vx * math.cos(0.5) + vy * math.sin(0.5),
            -vx * math.sin(0.5) + vy * math.cos(0.5),
            vz,
        ]
    out = tmp_path / "rot.json"
    assert main(["plan", str(_write(tmp_path, doc)), "--json", str(out)]) == 0
    got = json.loads(out.read_text())
    ref = tmp_path / "ref.json"
    assert main(["plan", str(TABLE1), "--json", str(ref)]) == 0
    want = json.loads(ref.read_text())
    assert got["chosen"] == want["chosen"]
    assert got["path_length"] == pytest.approx(want["path_length"], abs=0.5)
    assert got["nodes"][-1]["x"] == pytest.approx(doc["ownship"]["end"][0], abs=0.01)


@pytest.mark.fast
def test_infeasible_exit_code_and_reason(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = _base()
    doc["intruders"].append({"id": "Z", "position": [0, 91141, 8200], "velocity": [0, 0, 0]})
    out = tmp_path / "p.json"
    assert main(["plan", str(_write(tmp_path, doc)), "--json", str(out)]) == 1
    got = json.loads(out.read_text())
    assert got["status"] == "infeasible" and got["chosen"] is None and got["nodes"] == []
    assert "intruder Z is inside the separation volume of the end node" in got["reason"]
    assert all(c["reason"] for c in got["candidates"])


BAD: list[tuple[Callable[[Doc], object], str]] = [
    (lambda d: d.pop("ownship"), "ownship: missing"),
    (lambda d: d.__setitem__("wind", 3), "wind: unknown key"),
    (lambda d: d["planner"].__setitem__("node", 3), "planner.node: unknown key"),
    (
        lambda d: d["intruders"][3].__setitem__("velocity", [1, 2]),
        "intruders[3].velocity: expected 3 numbers, got 2",
    ),
    (
        lambda d: d["intruders"][0]["position"].__setitem__(1, float("nan")),
        "intruders[0].position[1]: expected a finite number",
    ),
    (
        lambda d: d["ownship"]["start"].__setitem__(2, float("inf")),
        "ownship.start[2]: expected a finite number",
    ),
    (lambda d: d["ownship"].__setitem__("speed", 0), "ownship.speed: expected a speed > 0, got 0"),
    (lambda d: d["ownship"].__setitem__("speed", -29), "ownship.speed: expected a speed > 0"),
    (lambda d: d["ownship"].__setitem__("speed", "29 kt"), "ownship.speed: expected a speed > 0"),
    (
        lambda d: d["ownship"].__setitem__("end", [0, 0, 9000]),
        "ownship.end: must differ horizontally from ownship.start",
    ),
    (
        lambda d: d["separation"].__setitem__("horizontal", -4000),
        "separation.horizontal: expected a length > 0, got -4000",
    ),
    (lambda d: d["units"].__setitem__("length", "furlong"), "units.length: expected one of"),
    (
        lambda d: d["planner"].__setitem__("nodes", 2),
        "planner.nodes: expected an integer between 3 and 1000, got 2",
    ),
    (
        lambda d: d["planner"].__setitem__("nodes", 5000),
        "planner.nodes: expected an integer between 3 and 1000, got 5000",
    ),
    (
        lambda d: d.__setitem__("adsb", {"nacp": 12}),
        "adsb.nacp: expected an integer between 0 and 11",
    ),
    (lambda d: d["planner"].__setitem__("replan_period", 0), "planner.replan_period: expected"),
    (lambda d: d["planner"].__setitem__("max_climb_deg", 95), "planner.max_climb_deg"),
    (lambda d: d["intruders"].append(dict(d["intruders"][0])), "intruders[10].id: duplicate id"),
]


@pytest.mark.parametrize(("mutate", "message"), BAD, ids=[m for _, m in BAD])
def test_bad_scenarios_exit_2_naming_file_key_and_problem(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    mutate: Callable[[Doc], object],
    message: str,
) -> None:
    doc = _base()
    mutate(doc)
    path = _write(tmp_path, doc, "bad.yaml")
    assert main(["plan", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and message in err, err


@pytest.mark.fast
def test_unreadable_and_malformed_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", str(tmp_path / "missing.yaml")]) == 2
    assert "missing.yaml: no such file" in capsys.readouterr().err
    path = _write(tmp_path, "name: [unclosed\n", "broken.yaml")
    assert main(["plan", str(path)]) == 2
    assert "broken.yaml: not valid YAML: line 2 column 1" in capsys.readouterr().err


@pytest.mark.fast
def test_duplicate_keys_are_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """yaml.safe_load keeps the last of two keys silently; a scenario refuses them."""
    text = TABLE1.read_text().replace("  nodes: 80", "  nodes: 80\n  nodes: 40")
    path = _write(tmp_path, text, "twice.yaml")
    assert main(["plan", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: not valid YAML: line " in err and "duplicate key 'nodes'" in err


@pytest.mark.parametrize("levels", [1000, 5000, 100_000])
def test_deeply_nested_scenario_is_one_line_exit_2(tmp_path: Path, levels: int) -> None:
    """Over the real CLI: no RecursionError traceback, no crash of libyaml's composer."""
    path = _write(tmp_path, "name: " + "[" * levels + "]" * levels + "\n", "deep.yaml")
    proc = subprocess.run(
        [sys.executable, "-m", "sepassured", "plan", str(path)],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-500:]
    assert proc.stdout == ""
    # the column is where the parser noticed: ours at the 65th level (column 70), or
    # libyaml's own limit first on PyYAML 6.0.4+ (column 1006)
    assert re.fullmatch(
        rf"sepassured plan: {re.escape(str(path))}: not valid YAML: line 1 column \d+: "
        r"nested deeper than 64 levels\n",
        proc.stderr,
    ), proc.stderr


def test_console_script_runs() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "sepassured", "plan", "paper_table3"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "paper-table3: ok" in proc.stdout


def test_a_closed_pipe_ends_quietly() -> None:
    """`sepassured plan SCENARIO | head -3` ended in a BrokenPipeError traceback."""
    with subprocess.Popen(
        [sys.executable, "-m", "sepassured", "plan", "paper_table1"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    ) as proc:
        assert proc.stdout is not None and proc.stderr is not None
        proc.stdout.close()  # the reader is gone before the plan is printed
        err = proc.stderr.read()
        proc.wait(timeout=120)
    assert err == b""
    assert proc.returncode == 141  # as a shell reports a process SIGPIPE stopped


def test_only_the_named_command_is_imported() -> None:
    code = (
        "import sys, contextlib, io\n"
        "from sepassured.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    assert main(['plan', 'paper_table1']) == 0\n"
        "print(sorted(m for m in sys.modules if m.startswith('sepassured.commands.')))\n"
        "print('sepassured.sim.closedloop' in sys.modules, 'mavsdk' in sys.modules)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    ).stdout.splitlines()
    assert out == ["['sepassured.commands.plan']", "False False"]
