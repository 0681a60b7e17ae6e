"""The one error tree of sepassured.

    SepAssuredError
    ├── InputError            bad input a person can fix (names file, key and problem)
    │   ├── ScenarioError     a scenario YAML file
    │   └── ConfigError       a daemon config YAML file
    ├── LinkError             the MAVLink link (socket, serial port, signing key)
    ├── MissionError          mission upload / download through MAVSDK
    ├── PlannerError          a planner invariant broke (a bug, never bad traffic)
    └── SitlError             the SITL evaluation could not run (an autopilot that does
                              not boot, arm or fly its mission; a namespace not made)

Third-party errors are wrapped where they enter (``raise MissionError(...) from exc``).
"""

from __future__ import annotations


class SepAssuredError(Exception):
    """Base of every error sepassured raises on purpose."""


class InputError(SepAssuredError):
    """Input a person can fix. ``source`` is the file (or stream), ``key`` the dotted key path."""

    def __init__(self, source: str, key: str, problem: str) -> None:
        self.source = source
        self.key = key
        self.problem = problem
        where = f"{source}: {key}" if key else source
        super().__init__(f"{where}: {problem}")


class ScenarioError(InputError):
    """A scenario file is malformed."""


class ConfigError(InputError):
    """A daemon configuration file is malformed."""


class LinkError(SepAssuredError):
    """The MAVLink link could not be opened or used."""


class MissionError(SepAssuredError):
    """A mission upload or download failed or was refused."""


class PlannerError(SepAssuredError):
    """The planner met a state that should be impossible (a bug)."""


class SitlError(SepAssuredError):
    """The SITL evaluation (``sepassured sitl-eval``) could not run to its end."""
