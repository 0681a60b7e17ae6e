"""The autopilot's ids bound to one source: the pure rules, then the link over real
loopback UDP with a real autopilot socket and a spoofer socket on another port."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable
from typing import Any

import pytest
from mavpeer import KEY, Packer, Peer, next_event, pending, run, types

from sepassured.mavlink.binding import (
    MAX_CONFLICT_SOURCES,
    AutopilotBinding,
    AutopilotConflict,
    Source,
    Verdict,
)
from sepassured.mavlink.link import Link
from sepassured.model.events import GlobalPosition, Heartbeat, LinkState, StatusText, TrafficReport

T = 1.0  # the binding's timeout in the pure tests
A = Source(transport="udp", address="127.0.0.1", port=5000)
B = Source(transport="udp", address="127.0.0.1", port=6000)
C = Source(transport="udp", address="127.0.0.1", port=7000)


# --------------------------------------------------------------------------- pure rules


@pytest.mark.fast
def test_the_first_autopilot_heartbeat_binds_and_other_frames_do_not() -> None:
    b = AutopilotBinding(T)
    assert b.claim(A, 0.0, heartbeat=False) is Verdict.UNBOUND and b.bound is None
    assert b.claim(A, 0.1, heartbeat=True) is Verdict.DELIVER and b.bound == A
    assert b.claim(A, 0.2, heartbeat=False) is Verdict.DELIVER
    assert b.conflict is None


@pytest.mark.fast
def test_another_source_while_the_bound_one_is_live_is_a_conflict_until_it_is_silent() -> None:
    b = AutopilotBinding(T)
    b.claim(A, 0.0, heartbeat=True)
    for i, t in enumerate((0.5, 0.8, 1.2)):
        b.claim(A, t, heartbeat=True)  # the autopilot keeps talking: still the autopilot's
        assert b.claim(B, t + 0.01, heartbeat=True) is Verdict.CONFLICT
        assert b.conflict is not None and b.conflict.frames == i + 1
    assert b.conflict == AutopilotConflict(
        bound=A, source=B, sources=(B,), first_seen_s=0.51, last_seen_s=1.21, frames=3
    )
    assert b.bound == A and b.claim(A, 1.5, heartbeat=False) is Verdict.DELIVER
    assert not b.expire(2.2) and b.conflict is not None  # 0.99 s of silence
    assert b.expire(2.22) and b.conflict is None


@pytest.mark.fast
def test_rebinding_needs_the_bound_source_silent_and_a_fresh_claimant() -> None:
    b = AutopilotBinding(T)
    b.claim(A, 0.0, heartbeat=True)
    assert b.claim(B, 0.9, heartbeat=True) is Verdict.CONFLICT  # A spoke 0.9 s ago
    # A falls silent; B keeps on: it was in conflict, so it needs T alone first.
    assert b.claim(B, 1.5, heartbeat=True) is Verdict.UNBOUND  # A silent, B not fresh
    assert b.claim(B, 1.9, heartbeat=True) is Verdict.UNBOUND and b.conflict is not None
    assert b.claim(B, 1.91, heartbeat=True) is Verdict.DELIVER and b.bound == B
    assert b.conflict is None  # over with the fresh period: one claimant left
    # C, never in conflict, could have bound at once after A's silence instead:
    c = AutopilotBinding(T)
    c.claim(A, 0.0, heartbeat=True)
    assert c.claim(C, 1.01, heartbeat=False) is Verdict.UNBOUND  # only a HEARTBEAT binds
    assert c.claim(C, 1.02, heartbeat=True) is Verdict.DELIVER and c.bound == C
    # and A coming back is now the conflict.
    assert c.claim(A, 1.5, heartbeat=True) is Verdict.CONFLICT and c.bound == C


@pytest.mark.fast
def test_two_claimants_with_nothing_bound_bind_neither() -> None:
    b = AutopilotBinding(T)
    assert b.claim(A, 0.0, heartbeat=False) is Verdict.UNBOUND
    assert b.claim(B, 0.1, heartbeat=True) is Verdict.CONFLICT
    assert b.claim(A, 0.2, heartbeat=True) is Verdict.CONFLICT
    assert b.bound is None and b.conflict is not None and b.conflict.bound is None
    assert set(b.conflict.sources) == {A, B}
    # A stops; B must then be alone for T after its last conflicting frame.
    assert b.claim(B, 1.1, heartbeat=True) is Verdict.CONFLICT  # A is live until 1.2
    assert b.claim(B, 1.3, heartbeat=True) is Verdict.UNBOUND
    assert b.claim(B, 2.11, heartbeat=True) is Verdict.DELIVER and b.bound == B


@pytest.mark.fast
def test_a_flood_of_sources_keeps_the_binding_and_bounded_reports() -> None:
    b = AutopilotBinding(T)
    b.claim(A, 0.0, heartbeat=True)
    for i in range(1000):
        s = Source(transport="udp", address="10.0.0.1", port=1024 + i)
        assert b.claim(s, 0.001 * i, heartbeat=True) is Verdict.CONFLICT
        if i % 100 == 0:
            assert b.claim(A, 0.001 * i, heartbeat=True) is Verdict.DELIVER
    assert b.bound == A and b.conflict is not None and b.conflict.frames == 1000
    assert len(b.conflict.sources) == MAX_CONFLICT_SOURCES
    assert b.conflict.source.port == 1024 + 999


@pytest.mark.fast
def test_sources_say_where_they_are() -> None:
    assert str(A) == "udp 127.0.0.1:5000"
    assert str(Source(transport="udp", address="127.0.0.1", port=1, link_id=3)).endswith(
        "link_id 3"
    )
    assert str(Source(transport="serial", address="/dev/ttyAMA0")) == "serial /dev/ttyAMA0"
    with pytest.raises(ValueError, match="timeout"):
        AutopilotBinding(0.0)


# --------------------------------------------------------------------------- over UDP


async def every(period_s: float, send: Callable[[], None]) -> None:
    while True:
        send()
        await asyncio.sleep(period_s)


@contextlib.asynccontextmanager
async def sending(*loops: tuple[float, Callable[[], None]]) -> Any:
    tasks = [asyncio.create_task(every(p, f)) for p, f in loops]
    try:
        yield
    finally:
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)


SPOOF_LAT_E7 = 481000000


@pytest.fixture
def peer() -> Any:
    """``peer(sysid, compid)``: a new UDP peer, closed after the test."""
    made: list[Peer] = []

    def make(sysid: int = 1, compid: int = 1) -> Peer:
        made.append(Peer(sysid, compid))
        return made[-1]

    yield make
    for p in made:
        p.close()


def types_of(events: list[Any]) -> list[str]:
    return [type(e).__name__ for e in events]


def test_a_heartbeat_spoofer_is_detected_counted_and_never_obeyed(peer: Any) -> None:
    """Issue 10, item 1: a third party on another port sends HEARTBEAT as system 1 /
    component 1, disarmed, faster than the autopilot, during the flight."""
    ap, spoofer = peer(), peer()
    seen: list[AutopilotConflict | None] = []
    spoofed = 0

    def spoof() -> None:
        nonlocal spoofed
        assert link_addr is not None
        spoofer.send(link_addr, spoofer.heartbeat(armed=False), spoofer.position(SPOOF_LAT_E7))
        spoofed += 2

    link_addr: tuple[str, int] | None = None

    async def body(link: Link) -> None:
        nonlocal link_addr, spoofed
        link.on_conflict = seen.append
        link_addr = to = link.local_address
        assert to is not None
        ap.send(to, ap.heartbeat())
        await link.wait_state(LinkState.CONNECTED, timeout_s=2.0)
        assert link.autopilot_source == Source(
            transport="udp", address="127.0.0.1", port=ap.addr[1]
        )
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        async with sending(
            (0.1, lambda: ap.send(to, ap.heartbeat(), ap.position())), (0.03, spoof)
        ):
            await asyncio.sleep(0.6)
            # The spoofer's ADS-B is traffic like any other's; its STATUSTEXT is not.
            spoofer.send(to, spoofer.adsb(0xBADBAD), spoofer.mav.statustext_encode(2, b"x"))
            spoofed += 2
            c = link.conflict
            assert c is not None and c.bound == link.autopilot_source
            assert c.source == Source(transport="udp", address="127.0.0.1", port=spoofer.addr[1])
            assert t0 < c.first_seen_s < t0 + 0.1 and c.last_seen_s > t0 + 0.5
            # Our replies go to the autopilot only, even while the spoofer speaks last.
            ap.drain()
            assert await link.send(StatusText(severity=2, text="DAA: conflict"))
            await asyncio.sleep(0.3)
            assert "STATUSTEXT" in types(ap.drain())
            assert spoofer.drain() == []  # not even our heartbeats
        stopped = loop.time()
        events = await pending(link)
        hbs = [e for e in events if isinstance(e, Heartbeat)]
        positions = [e for e in events if isinstance(e, GlobalPosition)]
        assert len(hbs) >= 6 and all(h.armed for h in hbs)  # no arm/disarm flapping
        assert len(positions) >= 6 and all(p.lat_deg == pytest.approx(47.1) for p in positions)
        assert [e.icao_address for e in events if isinstance(e, TrafficReport)] == [0xBADBAD]
        assert not any(isinstance(e, StatusText) for e in events)
        assert link.counters["conflicting_autopilot"] == spoofed
        assert link.conflict is not None and link.conflict.frames == spoofed
        # The spoofer has stopped: the conflict ends once it has been silent for the
        # timeout, while the autopilot carries on.
        async with sending((0.1, lambda: ap.send(to, ap.heartbeat()))):
            async with asyncio.timeout(2.0):
                while link.conflict is not None:
                    await asyncio.sleep(0.01)
            assert loop.time() - stopped >= 0.4
            assert link.state is LinkState.CONNECTED

    run(body, heartbeat_period_s=0.1, heartbeat_timeout_s=0.4, home_request_period_s=None)
    assert len(seen) == 2 and seen[0] is not None and seen[0].frames == 1 and seen[1] is None


def test_two_autopilots_claiming_system_one_do_not_flap(peer: Any) -> None:
    first, second = peer(), peer()

    async def body(link: Link) -> None:
        to = link.local_address
        assert to is not None
        first.send(to, first.heartbeat(armed=True))
        await link.wait_state(LinkState.CONNECTED, timeout_s=2.0)
        async with sending(
            (0.05, lambda: first.send(to, first.heartbeat(armed=True))),
            (0.05, lambda: second.send(to, second.heartbeat(armed=False))),
        ):
            await asyncio.sleep(0.5)
        hbs = [e for e in await pending(link) if isinstance(e, Heartbeat)]
        assert len(hbs) >= 6 and all(h.armed for h in hbs)
        assert link.conflict is not None and link.conflict.source.port == second.addr[1]

    link = run(body, heartbeat_period_s=None, home_request_period_s=None)
    assert link.counters["conflicting_autopilot"] >= 6


def test_the_autopilot_moves_to_a_new_address_only_after_the_old_one_fell_silent(
    peer: Any,
) -> None:
    old, new = peer(), peer()

    async def body(link: Link) -> None:
        to = link.local_address
        assert to is not None
        home = old.mav.home_position_encode(
            471000000, 85000000, 500000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0
        )
        old.send(to, old.heartbeat(), home)
        await link.wait_state(LinkState.CONNECTED, timeout_s=2.0)
        # The autopilot restarts and speaks from a new port once the old one is silent.
        await link.wait_state(LinkState.STALE, timeout_s=2.0)
        old.drain()
        await asyncio.sleep(0.25)
        assert set(types(old.drain())) == {"HEARTBEAT"}  # home known: no more requests
        new.send(to, new.heartbeat(), new.position(SPOOF_LAT_E7))
        await link.wait_state(LinkState.CONNECTED, timeout_s=2.0)
        assert link.autopilot_source is not None and link.autopilot_source.port == new.addr[1]
        pos = await next_event(link, GlobalPosition)
        assert isinstance(pos, GlobalPosition) and pos.lat_deg == pytest.approx(48.1)
        assert link.conflict is None
        # Our heartbeats now go to the new address only.
        old.drain()
        await asyncio.sleep(0.25)
        got = types(new.drain())  # and asks the new autopilot for its home
        assert "HEARTBEAT" in got and "COMMAND_LONG" in got and old.drain() == []
        # The old address coming back is the conflict now.
        old.send(to, old.heartbeat(armed=False))
        await asyncio.sleep(0.1)
        assert link.conflict is not None and link.conflict.source.port == old.addr[1]
        assert not [e for e in await pending(link) if isinstance(e, Heartbeat)]

    run(body, heartbeat_period_s=0.1, heartbeat_timeout_s=0.3, home_request_period_s=0.1)


def test_a_spoofer_that_outlives_the_autopilot_waits_a_fresh_period(peer: Any) -> None:
    ap, spoofer = peer(), peer()
    timeout_s = 0.3

    async def body(link: Link) -> None:
        to = link.local_address
        assert to is not None
        loop = asyncio.get_running_loop()
        ap.send(to, ap.heartbeat())
        await link.wait_state(LinkState.CONNECTED, timeout_s=2.0)
        bound_at: list[float] = []

        def spoof() -> None:
            spoofer.send(to, spoofer.heartbeat(armed=False))
            if link.autopilot_source is not None and link.autopilot_source.port == spoofer.addr[1]:
                bound_at.append(loop.time())

        async with sending((0.02, spoof)):
            async with sending((0.05, lambda: ap.send(to, ap.heartbeat()))):
                await asyncio.sleep(0.3)
            ap_last = loop.time()  # the autopilot dies; the spoofer keeps on
            async with asyncio.timeout(3.0):
                while not bound_at:
                    await asyncio.sleep(0.01)
        # The spoofer was in conflict until the autopilot had been silent for the
        # timeout, and then needed a whole timeout alone before it could bind.
        assert bound_at[0] - ap_last >= 2 * timeout_s - 0.1
        disarmed = [e for e in await pending(link) if isinstance(e, Heartbeat) and not e.armed]
        assert disarmed  # from its binding on, it is the autopilot

    run(body, heartbeat_period_s=None, heartbeat_timeout_s=timeout_s, home_request_period_s=None)


@pytest.mark.fast
def test_on_a_signed_link_the_signature_link_id_is_part_of_the_source(peer: Any) -> None:
    """Behind a router both senders share one address: the signature tells them apart."""
    router = peer()
    ap, other = Packer(1, 1, key=KEY, link_id=0), Packer(1, 1, key=KEY, link_id=7)

    async def body(link: Link) -> None:
        to = link.local_address
        assert to is not None
        router.sock.sendto(ap.frame(ap.heartbeat()), to)
        await link.wait_state(LinkState.CONNECTED, timeout_s=2.0)
        router.sock.sendto(other.frame(other.heartbeat(armed=False)), to)
        router.sock.sendto(ap.frame(ap.position()), to)
        events = await pending(link, quiet_s=0.3)
        assert types_of(events) == ["Heartbeat", "GlobalPosition"]
        assert isinstance(events[0], Heartbeat) and events[0].armed
        c = link.conflict
        assert link.autopilot_source is not None and link.autopilot_source.link_id == 0
        assert c is not None and c.source.link_id == 7 and c.source.port == router.addr[1]

    link = run(body, signing_key=KEY, heartbeat_period_s=None, home_request_period_s=None)
    assert link.counters["conflicting_autopilot"] == 1
