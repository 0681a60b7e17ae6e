"""The independent continuous-time checker against closed-form cases and the oracle."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st
from oracle import min_ratio

from sepassured import separation
from sepassured.model.plan import IntruderState, Node, Separation

pytestmark = pytest.mark.fast

SEP = Separation(horizontal_m=1000.0, vertical_m=150.0)


def _line(t1: float, y1: float, z: float = 0.0) -> tuple[Node, Node]:
    return (Node(t_s=0.0, x_m=0.0, y_m=0.0, z_m=z), Node(t_s=t1, x_m=0.0, y_m=y1, z_m=z))


def test_head_on_loss_lasts_two_radii_over_closing_speed() -> None:
    nodes = _line(100.0, 2000.0)  # 20 m/s
    head_on = IntruderState(id="H", position_m=(0.0, 4000.0, 50.0), velocity_mps=(0, -30, 0))
    report = separation.check(nodes, [head_on], SEP)
    assert len(report.losses) == 1
    loss = report.losses[0]
    # they meet at t = 4000 / 50 = 80 s; LOS while |dy| < 1000: 2000 / 50 = 40 s
    assert loss.start_s == pytest.approx(60.0) and loss.end_s == pytest.approx(100.0)
    assert report.los_seconds == pytest.approx(40.0)
    assert report.min_ratio == pytest.approx(50 / 150, rel=1e-6)
    # the ratio is flat at 1/3 while dh / 1000 <= 1/3: from t = 73.3 s to 86.7 s
    assert report.worst_time_s is not None and 73.3 <= report.worst_time_s <= 86.7


def test_vertical_separation_alone_is_enough() -> None:
    nodes = _line(100.0, 2000.0)
    above = IntruderState(id="A", position_m=(0.0, 1000.0, 150.0), velocity_mps=(0, 0, 0))
    report = separation.check(nodes, [above], SEP)
    assert report.safe and report.min_ratio == pytest.approx(1.0)


def test_until_cuts_the_check() -> None:
    nodes = _line(100.0, 2000.0)
    late = IntruderState(id="L", position_m=(0.0, 1900.0, 0.0), velocity_mps=(0, 0, 0))
    assert not separation.check(nodes, [late], SEP).safe
    assert separation.check(nodes, [late], SEP, until_s=40.0).safe


@given(
    st.lists(st.tuples(st.floats(-3000, 3000), st.floats(-300, 300)), min_size=2, max_size=6),
    st.lists(
        st.tuples(
            st.floats(-5000, 5000),
            st.floats(-2000, 8000),
            st.floats(-400, 400),
            st.floats(-80, 80),
            st.floats(-80, 80),
            st.floats(-10, 10),
        ),
        min_size=1,
        max_size=4,
    ),
)
def test_agrees_with_dense_sampling(
    path: list[tuple[float, float]],
    intruders: list[tuple[float, float, float, float, float, float]],
) -> None:
    nodes = [Node(t_s=40.0 * k, x_m=x, y_m=600.0 * k, z_m=z) for k, (x, z) in enumerate(path)]
    intr = [
        IntruderState(id=str(j), position_m=v[:3], velocity_mps=v[3:])
        for j, v in enumerate(intruders)
    ]
    report = separation.check(nodes, intr, SEP)
    sampled, _, _ = min_ratio(
        [(n.t_s, n.x_m, n.y_m, n.z_m) for n in nodes],
        [(i.position_m, i.velocity_mps, 0.0) for i in intr],
        SEP.horizontal_m,
        SEP.vertical_m,
        step_s=0.05,
    )
    assert report.min_ratio <= sampled + 1e-9
    assert sampled - report.min_ratio < 0.02  # sampling 0.05 s cannot miss more than this
    if sampled < 0.99:
        assert not report.safe
    if report.min_ratio > 1.0 + 1e-9:
        assert report.safe
