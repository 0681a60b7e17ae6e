"""MAVSDK's callback API on asyncio: one call under a timeout, retries, parameter reads.

The mission adapter (:mod:`sepassured.mission`) drives MAVSDK's MissionRaw through the
``*_async`` calls, whose callback runs on a MAVSDK thread: :func:`call` bridges it into
an asyncio future (no thread blocks while the autopilot answers) and sorts the result
into success, a transient failure worth another attempt (:class:`Transient`) and the
autopilot's refusal (:class:`Refused`); :func:`with_retries` retries the transient ones
with a doubling backoff and turns the rest into a :class:`sepassured.errors.MissionError`.
:func:`read_parameters` runs the Param plugin's blocking getters on a worker thread.
:func:`route_mavsdk_logs` sends MAVSDK's own log lines to Python logging.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import Callable, Sequence
from typing import Any

from sepassured.errors import MissionError

log = logging.getLogger("sepassured.mission")
_mavsdk_log = logging.getLogger("sepassured.mavsdk")

TRANSIENT = frozenset(
    {"UNKNOWN", "ERROR", "BUSY", "TIMEOUT", "PROTOCOL_ERROR", "TRANSFER_CANCELLED", "NO_SYSTEM"}
)
"""MissionRawResult names worth another attempt; the rest are the autopilot's 'no'."""

Start = Callable[[Callable[..., None]], None]
"""Starts one MAVSDK ``*_async`` call with the callback it is given."""


class Transient(Exception):
    """A call that timed out or got a transient result: worth another attempt."""

    def __init__(self, what: str) -> None:
        super().__init__(what)
        self.what = what


class Refused(Exception):
    """The autopilot's refusal (DENIED, unsupported, ...): not retried."""

    def __init__(self, what: str) -> None:
        super().__init__(what)
        self.what = what


def resolve(future: asyncio.Future[Any], value: Any) -> None:
    """Set ``future`` to ``value`` unless it is done (a late callback after a timeout)."""
    if not future.done():
        future.set_result(value)


async def call(
    loop: asyncio.AbstractEventLoop,
    what: str,
    start: Start,
    cancel: Callable[[], object] | None,
    *,
    timeout_s: float,
) -> tuple[Any, ...]:
    """Start one MAVSDK ``*_async`` call and await its callback within ``timeout_s``.

    Returns the callback's data (after the result); transient failures raise
    :class:`Transient`, refusals :class:`Refused`. On a timeout ``cancel`` (MAVSDK's
    cancel of the transfer) is called, so the retry does not find MAVSDK BUSY.
    """
    from mavsdk.plugins.mission_raw import MissionRawResult

    done: asyncio.Future[tuple[Any, ...]] = loop.create_future()

    def callback(result: Any, *data: Any) -> None:
        with contextlib.suppress(RuntimeError):  # the loop is gone
            loop.call_soon_threadsafe(resolve, done, (result, *data[:-1]))

    try:
        async with asyncio.timeout(timeout_s):
            start(callback)
            result, *data = await done
    except TimeoutError as exc:
        if cancel is not None:
            with contextlib.suppress(Exception):
                cancel()
        raise Transient(f"{what}: no answer within {timeout_s:g} s") from exc
    name = getattr(result, "name", str(result))
    if result == MissionRawResult.SUCCESS:
        return tuple(data)
    if name in TRANSIENT:
        raise Transient(f"{what}: {name}")
    raise Refused(f"{what}: the autopilot answered {name}")


async def with_retries(
    loop: asyncio.AbstractEventLoop,
    what: str,
    start: Start,
    cancel: Callable[[], object] | None = None,
    *,
    timeout_s: float,
    retries: int,
    backoff_s: float,
    accept: frozenset[str] = frozenset(),
) -> tuple[tuple[Any, ...], int]:
    """:func:`call`, retried ``retries`` times on a transient failure (pausing
    ``backoff_s``, doubled each time); returns (data, attempts). A refusal whose text
    holds a word of ``accept`` (e.g. NO_MISSION_AVAILABLE) returns no data; any other
    refusal, or the last transient failure, raises MissionError."""
    delay = backoff_s
    last = ""
    for attempt in range(1, retries + 2):
        try:
            return await call(loop, what, start, cancel, timeout_s=timeout_s), attempt
        except Refused as exc:
            if any(word in exc.what for word in accept):
                return (), attempt
            raise MissionError(exc.what) from None
        except Transient as exc:
            last = exc.what
            log.info("mission adapter: %s (attempt %d of %d)", last, attempt, retries + 1)
            if attempt <= retries:
                await asyncio.sleep(delay)
                delay *= 2
    raise MissionError(f"{last}; gave up after {retries + 1} attempts")


async def read_parameters(
    param: Any, loop: asyncio.AbstractEventLoop, wanted: Sequence[Sequence[str]], timeout_s: float
) -> dict[str, float]:
    """For each group of ``wanted`` names the value of the first the autopilot has,
    through the Param plugin ``param``: its blocking calls on a worker thread, one at a
    time, within ``timeout_s``. What it lacks, refuses or does not answer in time is
    simply not in the result."""
    deadline = loop.time() + timeout_s
    out: dict[str, float] = {}

    def read(name: str) -> float | None:
        for getter in (param.get_param_float, param.get_param_int):
            try:
                return float(getter(name))
            except Exception:  # MAVSDK's ParamError: missing, wrong type, timeout
                continue
        return None

    for group in wanted:
        for name in group:
            left = deadline - loop.time()
            if left <= 0:
                return out
            try:
                async with asyncio.timeout(left):
                    value = await loop.run_in_executor(None, read, name)
            except TimeoutError:
                return out
            if value is not None and math.isfinite(value):
                out[name] = value
                break
    return out


# ------------------------------------------------------------------------ MAVSDK logs

_logs_routed = False

_MAVSDK_NOISE = ("No raw connection available", "Sending message failed")
"""MAVSDK warnings that a raw:// server component (the simulator) always triggers once
while it starts up; logged at DEBUG."""


def route_mavsdk_logs() -> None:
    """Send MAVSDK's own log lines (otherwise printed to stdout) to Python logging."""
    global _logs_routed
    if _logs_routed:
        return
    from mavsdk import LogLevel, log_subscribe

    levels = {
        LogLevel.DEBUG: logging.DEBUG,
        LogLevel.INFO: logging.INFO,
        LogLevel.WARN: logging.WARNING,
        LogLevel.ERROR: logging.ERROR,
    }

    def handler(level: Any, message: str, _file: str | None, _line: int) -> bool:
        with contextlib.suppress(Exception):  # never raise into a C callback
            py_level = levels.get(level, logging.INFO)
            if message.startswith(_MAVSDK_NOISE):
                py_level = logging.DEBUG
            _mavsdk_log.log(py_level, "%s", message)
        return True

    log_subscribe(handler)
    _logs_routed = True
