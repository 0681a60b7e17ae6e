"""A constant wind, as pilots say it: a speed and the direction it blows *from*."""

from __future__ import annotations

import argparse
import math
import re

from sepassured.errors import InputError
from sepassured.model import finite, frozen
from sepassured.units import SPEED_UNITS_MPS

_WIND = re.compile(r"^\s*([-+0-9.eE]+)\s*(m/s|kt)?\s*@\s*([-+0-9.eE]+)\s*$")


@frozen
class Wind:
    """``speed_mps`` from ``from_deg`` (clockwise from true north, meteorological: a
    wind from 270 blows toward the east). The default is calm."""

    speed_mps: float = 0.0
    from_deg: float = 0.0

    def __post_init__(self) -> None:
        finite("wind", self.speed_mps, self.from_deg)
        if self.speed_mps < 0:
            raise ValueError(f"wind: speed: expected >= 0, got {self.speed_mps}")
        object.__setattr__(self, "from_deg", self.from_deg % 360.0)

    @property
    def enu_mps(self) -> tuple[float, float, float]:
        """The air's velocity, east/north/up (where it moves *to*)."""
        to = math.radians(self.from_deg + 180.0)
        return (self.speed_mps * math.sin(to), self.speed_mps * math.cos(to), 0.0)

    @property
    def calm(self) -> bool:
        return self.speed_mps == 0.0

    @classmethod
    def parse(cls, text: str, source: str = "--wind") -> Wind:
        """``SPEED@FROM_DEG``: ``10@270`` (m/s), ``19kt@270`` or ``10 m/s @ 270``."""
        m = _WIND.match(text)
        if m is None:
            raise InputError(source, text, "expected SPEED@FROM_DEG, e.g. 10@270 (m/s) or 19kt@270")
        try:
            speed = float(m.group(1)) * SPEED_UNITS_MPS[m.group(2) or "m/s"]
            return cls(speed_mps=speed, from_deg=float(m.group(3)))
        except ValueError as exc:
            raise InputError(source, text, str(exc).removeprefix("wind: ")) from None

    def __str__(self) -> str:
        return f"{self.speed_mps:.1f} m/s from {self.from_deg:03.0f} deg"


CALM = Wind()


def wind_argument(text: str) -> Wind:
    """``--wind SPEED@FROM_DEG`` for argparse (a bad value is a usage error, exit 2)."""
    try:
        return Wind.parse(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(f"{text!r}: {exc.problem}") from None
