"""The MIT LL encounter models: the parameter files parse, and what the sampler draws is
what the counts say (chi-square on 10^5 draws), one transition at a time too, and the
tracks it integrates are physical."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from sepassured.encounters.bayes import (
    MODEL_FILES,
    bundled_model_path,
    load_model,
    parse_model,
)
from sepassured.encounters.sampler import Sampler, sampler_for
from sepassured.errors import InputError
from sepassured.units import FPM_MPS, FT_M, KT_MPS

DRAWS = 100_000
ALPHA = 1e-3
"""Significance of the goodness-of-fit tests (the seeds are fixed: a failure is a bug)."""


def _chi2(observed: np.ndarray, expected_p: np.ndarray) -> float:
    """p-value of a chi-square goodness of fit, bins with < 5 expected pooled."""
    expected = expected_p / expected_p.sum() * observed.sum()
    small = expected < 5
    if small.any():
        observed = np.append(observed[~small], observed[small].sum())
        expected = np.append(expected[~small], expected[small].sum())
        if expected[-1] == 0:
            observed, expected = observed[:-1], expected[:-1]
    return float(stats.chisquare(observed, expected).pvalue)


@pytest.mark.fast
def test_fwse_parses_to_its_published_sizes() -> None:
    m = load_model("fwse")
    assert sum(c.size for c in m.initial.counts if c is not None) == 183_145
    assert sum(c.size for c in m.transition.counts if c is not None) == 74_480
    assert m.initial.labels == ("G", "A", "L", "v", "\\dot v", "\\dot h", "\\dot \\psi")
    assert m.initial.arity == (5, 4, 4, 8, 5, 7, 7)
    # fully connected initial network in index order; the (t+1) rates' parents
    assert m.initial.parents[6] == (0, 1, 2, 3, 4, 5)
    assert m.transition.parents[7:] == ((2, 3, 4, 5, 6), (1, 2, 4, 5, 6), (2, 3, 4, 6))
    assert m.temporal_map == ((4, 7), (5, 8), (6, 9))
    assert m.edges[2] == (50.0, 500.0, 1200.0, 3000.0, 5000.0)
    assert m.edges[0] is None and m.edges[1] is None
    assert m.resample_rates[6] == pytest.approx(0.116801)
    # the bins spanning zero: acceleration, vertical rate, turn rate
    assert [m.zero_bin(i) for i in (4, 5, 6)] == [2, 3, 3]
    for name in MODEL_FILES:
        other = load_model(name)
        assert other.name == name and other.initial.arity == m.initial.arity
        assert bundled_model_path(name).with_name("LICENSE").is_file()


@pytest.mark.fast
def test_bad_model_files_name_the_file_and_the_section(tmp_path: Path) -> None:
    text = bundled_model_path("fwse").read_text(encoding="utf-8")
    lines = text.splitlines()
    i = lines.index("# N_transition")
    short = "\n".join([*lines[: i + 1], " ".join(lines[i + 1].split()[:-3]), *lines[i + 2 :]])
    with pytest.raises(InputError, match=r"bad\.txt: N_transition: expected 74480 counts"):
        parse_model(short, source="bad.txt")
    no_rates = "\n".join(lines[: lines.index("# resample_rates")])
    with pytest.raises(InputError, match="resample_rates: section missing"):
        parse_model(no_rates, source="bad.txt")
    edges = text.replace("-8 -6 -4.5 -1.5 1.5 4.5 6 8", "-8 -6 -4.5 -1.5 1.5 4.5 6")
    with pytest.raises(InputError, match=r"boundaries\[7\]: expected 8 numbers, got 7"):
        parse_model(edges, source="bad.txt")
    with pytest.raises(InputError, match="cannot read"):
        load_model(str(tmp_path / "missing.txt"))
    with pytest.raises(InputError, match="--model: glider: expected one of fwse"):
        bundled_model_path("glider")


def _count_marginal(counts: np.ndarray) -> np.ndarray:
    out: np.ndarray = counts.sum(axis=0)
    return out


@pytest.mark.fast
@pytest.mark.parametrize("name", ["fwse", "rotorcraft"])
def test_initial_marginals_match_the_counts(name: str) -> None:
    s = sampler_for(name)
    m = s.model
    bins = s.initial_bins(np.random.default_rng(12), DRAWS)
    for label in ("v", "\\dot h", "\\dot \\psi", "L"):
        var = m.index(label)
        counts = m.initial.counts[var]
        assert counts is not None
        observed = np.bincount(bins[:, var], minlength=m.initial.arity[var])
        p = _chi2(observed, _count_marginal(counts))
        assert p > ALPHA, f"{name} {label}: chi-square p = {p:.2g}"


@pytest.mark.fast
def test_conditional_draws_follow_their_column() -> None:
    """Fixing G, A and L picks one column of v's table: the draws follow that column
    (which only the file's column-major, first-parent-fastest layout gives)."""
    s = sampler_for("fwse")
    m = s.model
    fixed = {"G": 0, "A": 3, "L": 1}
    bins = s.initial_bins(np.random.default_rng(5), DRAWS, fixed)
    assert (bins[:, 2] == 1).all()
    counts = m.initial.counts[m.index("v")]
    assert counts is not None
    column = counts[0 + 5 * 3 + 5 * 4 * 1]
    observed = np.bincount(bins[:, 3], minlength=8)
    assert _chi2(observed, column + 1.0) > ALPHA
    # ... and a wrong column (another layer) is told apart
    assert _chi2(observed, counts[0 + 5 * 3 + 5 * 4 * 3] + 1.0) < 1e-12


@pytest.mark.fast
def test_one_transition_follows_the_transition_counts() -> None:
    """From one fixed state, the next turn-rate bin is distributed as its counts say."""
    s = sampler_for("fwse")
    m = s.model
    # mainland, other airspace, 500-1200 ft, 90-120 kt, steady, level, turning 1.5-4.5 deg/s
    state = {"G": 0, "A": 3, "L": 1, "v": 3, "\\dot v": 2, "\\dot h": 3, "\\dot \\psi": 4}
    tracks = s.tracks(np.random.default_rng(3), 20_000, 1, fixed=state, alt_m=800 * FT_M)
    nxt = s.bin_of(6, np.array([t.turn_rate_dps[1] for t in tracks]))
    counts = m.transition.counts[9]
    assert counts is not None
    # parents of psi(t+1): L, v, vdot(t), psidot(t), the first fastest
    j = 1 + 4 * 3 + 4 * 8 * 2 + 4 * 8 * 5 * 4
    assert _chi2(np.bincount(nxt, minlength=7), counts[j] + 1.0) > ALPHA
    # the turn goes on most of the time, and within a kept bin the value mostly stays
    same_bin = nxt == 4
    assert same_bin.mean() > 0.9
    kept = np.array([t.turn_rate_dps[1] == t.turn_rate_dps[0] for t in tracks])[same_bin]
    assert kept.mean() == pytest.approx(1 - m.resample_rates[6], abs=0.01)


def test_tracks_stay_physical() -> None:
    s = sampler_for("fwme")
    tracks = s.tracks(np.random.default_rng(8), 300, 600, fixed={"G": 0, "A": 3, "L": 0})
    for t in tracks:
        assert t.time_s.shape == (601,) and np.all(np.diff(t.time_s) == 1.0)
        assert np.all(t.speed_mps > 0) and np.all(t.speed_mps < 300 * KT_MPS)
        assert np.all(np.abs(t.turn_rate_dps) <= 8.0)
        assert np.all(np.abs(t.vertical_rate_mps) <= 2000 * FPM_MPS + 1e-9)
        assert np.all(np.abs(t.accel_mps2) <= 2 * KT_MPS + 1e-9)
        # the layer: the track started in 50-500 ft
        assert 50 * FT_M <= t.alt_m[0] <= 500 * FT_M
        # integration: each second moves at the sample's velocity, rates change the state
        step = np.diff(t.position_m, axis=0)
        assert np.allclose(step, t.velocity_mps[:-1], atol=1e-9)
        assert np.allclose(np.diff(t.speed_mps), t.accel_mps2[:-1], atol=1e-9)
        turn = (np.diff(t.heading_deg) + 180.0) % 360.0 - 180.0
        assert np.allclose(turn, t.turn_rate_dps[:-1], atol=1e-9)
    # the model flies: most tracks turn or climb at some time, not all the time
    turning = np.mean([np.mean(t.turn_rate_dps != 0) for t in tracks])
    assert 0.05 < turning < 0.8
    speeds = np.array([t.speed_mps[0] for t in tracks]) / KT_MPS
    assert 60 < float(np.median(speeds)) < 165


@pytest.mark.fast
def test_sampling_is_reproducible_and_rejects_nothing_it_should_keep() -> None:
    s = Sampler(load_model("rotorcraft"))
    a = s.tracks(np.random.default_rng(1), 5, 120, fixed={"G": 0, "A": 3, "L": 1})
    b = s.tracks(np.random.default_rng(1), 5, 120, fixed={"G": 0, "A": 3, "L": 1})
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.position_m, y.position_m)
    assert len({round(float(t.speed_mps[0]), 6) for t in a}) == 5
    assert all(math.isfinite(float(t.alt_m[-1])) for t in a)
    with pytest.raises(InputError, match="bin 9 outside"):
        s.initial_bins(np.random.default_rng(1), 3, {"L": 9})
