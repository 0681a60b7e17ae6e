"""Monte Carlo: encounters from one seed, the same table inline, in a process pool and on
a Dask cluster (LocalCluster on 127.0.0.1), and the CLI's JSON."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from sepassured import cli
from sepassured.errors import InputError
from sepassured.montecarlo import (
    VARIANTS,
    MonteCarloConfig,
    format_table,
    make_encounter,
    run_encounter,
    run_montecarlo,
    summarise,
)

# tiny encounters: a few seconds per test on a shared 2-core machine
TINY = MonteCarloConfig(
    encounters=2,
    seed=7,
    max_intruders=3,
    min_length_nmi=3.0,
    max_length_nmi=3.5,
    variants=("sepassured", "none", "reactive-perpendicular"),
)


@pytest.mark.fast
def test_encounters_are_random_but_reproducible_from_the_seed() -> None:
    cfg = MonteCarloConfig(encounters=40, seed=3, manoeuvre_probability=0.5)
    encs = [make_encounter(cfg.seed, i, cfg) for i in range(cfg.encounters)]
    again = make_encounter(cfg.seed, 5, cfg)
    assert again.scenario.intruders == encs[5].scenario.intruders
    assert again.manoeuvres == encs[5].manoeuvres and again.adsb_seed == encs[5].adsb_seed
    other = make_encounter(cfg.seed + 1, 5, cfg)
    assert other.scenario.intruders != encs[5].scenario.intruders
    counts = [len(e.scenario.intruders) for e in encs]
    assert min(counts) >= 1 and max(counts) <= 20 and len(set(counts)) > 5
    kinds = {k for e in encs for k in e.kinds}
    assert kinds == {"crossing", "head-on", "overtaking", "climbing", "descending"}
    manoeuvres = [m for e in encs for m in e.manoeuvres]
    assert manoeuvres and any(m.vertical_speed_mps for m in manoeuvres)
    assert all(abs(m.turn_rate_dps) <= 3.0 for m in manoeuvres)
    lengths = [e.scenario.end_m[1] / 1852 for e in encs]
    assert min(lengths) >= 5.0 and max(lengths) <= 8.0
    # the conflicts come after the lead-in: nobody is near the start at t = 0
    for e in encs:
        for i in e.scenario.intruders:
            h = math.hypot(*i.position_m[:2])
            assert h > 1219.2 or abs(i.position_m[2] - e.scenario.start_m[2]) > 152.4
    assert len({e.adsb_seed for e in encs}) == len(encs)


def test_same_seed_same_table_inline_and_in_a_process_pool() -> None:
    inline = run_montecarlo(TINY, workers=1)
    pooled = run_montecarlo(TINY, workers=2)
    assert [r.index for r in pooled] == [0, 1]
    a, b = summarise(inline), summarise(pooled)
    assert format_table(a, timing=False) == format_table(b, timing=False)
    for x, y in zip(inline, pooled, strict=True):
        for v in TINY.variants:
            assert x.runs[v].los_seconds == y.runs[v].los_seconds
            assert x.runs[v].path_length_m == y.runs[v].path_length_m
    # each variant flew, and the table has one row per variant
    assert [r.variant for r in a] == list(TINY.variants)
    none = next(r for r in a if r.variant == "none")
    assert none.path_penalty_m == 0.0 and none.replans_mean == 0.0


def test_dask_local_cluster_gives_the_process_pool_results() -> None:
    distributed = pytest.importorskip("dask.distributed")
    cfg = MonteCarloConfig(
        encounters=2,
        seed=11,
        max_intruders=2,
        min_length_nmi=3.0,
        max_length_nmi=3.0,
        variants=("sepassured-k0", "reactive-vertical"),
    )
    local = run_montecarlo(cfg, workers=2)
    seen: list[tuple[int, int]] = []
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        protocol="tcp://",
        scheduler_port=0,
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        remote = run_montecarlo(
            cfg, scheduler=cluster.scheduler_address, progress=lambda d, n: seen.append((d, n))
        )
    assert seen[-1] == (2, 2)
    assert format_table(summarise(remote), timing=False) == format_table(
        summarise(local), timing=False
    )
    assert [r.runs["reactive-vertical"].min_separation_ratio for r in remote] == [
        r.runs["reactive-vertical"].min_separation_ratio for r in local
    ]


@pytest.mark.fast
def test_cli_writes_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "mc.json"
    code = cli.main(
        [
            "montecarlo",
            "--encounters", "1",
            "--seed", "2",
            "--workers", "1",
            "--max-intruders", "2",
            "--length-nmi", "3", "3",
            "--variants", "none,reactive-vertical",
            "--json", str(out),
        ]
    )  # fmt: skip
    assert code == cli.EXIT_OK
    text = capsys.readouterr()
    assert "no avoidance" in text.out and "climb/descend" in text.out
    assert "1/1 encounters" in text.err
    doc = json.loads(out.read_text())
    assert doc["config"]["seed"] == 2 and doc["config"]["variants"] == ["none", "reactive-vertical"]
    assert [row["variant"] for row in doc["summary"]] == ["none", "reactive-vertical"]
    assert set(doc["encounters"][0]["runs"]) == {"none", "reactive-vertical"}
    enc = doc["encounters"][0]
    assert enc["runs"]["none"]["path_length_m"] > 5000 and 1 <= enc["intruders"] <= 2
    # the same encounter rebuilt in code flies to the same numbers
    cfg = MonteCarloConfig(
        encounters=1, seed=2, max_intruders=2, min_length_nmi=3, max_length_nmi=3,
        variants=("none",),
    )  # fmt: skip
    again = run_encounter(2, 0, cfg)
    assert round(again.runs["none"].los_seconds, 4) == enc["runs"]["none"]["los_seconds"]


@pytest.mark.fast
def test_bad_input_is_a_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["montecarlo", "--encounters", "0"]) == cli.EXIT_BAD_INPUT
    assert "encounters: expected >= 1" in capsys.readouterr().err
    assert cli.main(["montecarlo", "--variants", "sepassured,bogus"]) == cli.EXIT_BAD_INPUT
    assert "variants" in capsys.readouterr().err
    with pytest.raises(InputError, match="max_intruders"):
        MonteCarloConfig(min_intruders=5, max_intruders=2)
    assert set(VARIANTS) >= {"sepassured", "sepassured-k0", "none"}


def test_model_run_writes_the_variants_contract_and_plots(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "mc.json"
    code = cli.main(
        [
            "montecarlo",
            "--model", "fwse",
            "--encounters", "2",
            "--seed", "3",
            "--workers", "1",
            "--variants", "sepassured,none,clairvoyant",
            "--json", str(out),
            "--plots", str(tmp_path / "plots"),
        ]
    )  # fmt: skip
    assert code == cli.EXIT_OK
    text = capsys.readouterr().out
    assert "MIT LL fwse model" in text and "risk ratio [95% CI]" in text
    doc = json.loads(out.read_text())
    assert doc["config"]["model"] == "fwse" and doc["config"]["max_wind_mps"] == 10.0
    keys = {
        "encounters", "nmac", "lowc", "los", "risk_ratio", "risk_ratio_ci", "lowc_ratio",
        "lowc_ratio_ci", "mean_path_penalty",
    }  # fmt: skip
    assert set(doc["variants"]) == {"sepassured", "none", "clairvoyant"}
    for v in doc["variants"].values():
        assert set(v) == keys and v["encounters"] == 2
    none = doc["variants"]["none"]
    # ratios against no avoidance: none against itself is 1 where it had events
    assert none["lowc_ratio"] in (None, 1.0) and none["mean_path_penalty"] == 0.0
    sep = doc["variants"]["sepassured"]
    if none["lowc"]:
        assert sep["lowc_ratio"] == pytest.approx(sep["lowc"] / none["lowc"])
        assert len(sep["lowc_ratio_ci"]) == 2 and sep["lowc_ratio_ci"][0] <= sep["lowc_ratio"]
    else:
        assert sep["lowc_ratio"] is None and sep["lowc_ratio_ci"] is None
    bound = doc["clairvoyant_bound"]
    assert set(bound) == {"los", "lowc", "nmac"}
    hit = [e for e in doc["encounters"] if e["runs"]["sepassured"]["los_seconds"] > 0]
    assert bound["los"]["sepassured"] == len(hit)
    assert bound["los"]["also_clairvoyant"] == sum(
        e["runs"]["clairvoyant"]["los_seconds"] > 0 for e in hit
    )
    enc = doc["encounters"][0]
    assert enc["weight"] > 0 and 0 <= enc["wind"]["speed_mps"] <= 10
    assert len(enc["design"]) == 1 and 120 <= enc["design"][0]["cpa_s"] <= 300
    assert {"nmac", "lowc", "hmd_m", "vmd_m"} <= set(enc["runs"]["none"])
    for name in ("hmd_vmd.png", "risk_ratio.png", "example.png"):
        assert (tmp_path / "plots" / name).stat().st_size > 10_000
    with pytest.raises(SystemExit) as usage:  # argparse: a usage error, exit 2
        cli.main(["montecarlo", "--model", "fwse", "--wind", "8@"])
    assert usage.value.code == 2
    assert "--wind: '8@': expected SPEED@FROM_DEG" in capsys.readouterr().err
