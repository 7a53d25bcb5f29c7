"""Stand-in for Assetto Corsa's ``ac`` module: the calls the plugin makes, answered by the game.

``GAME`` is set by ``game.py`` before the plugin is imported; every car query is passed to
it. ``ac.log`` and ``ac.console`` print to stdout, which the test's helper keeps as the
plugin's log.
"""

from __future__ import annotations

import sys
from typing import Any

GAME: Any = None


def log(text: str) -> None:
    """AC's log file: here the process's stdout (one line per call)."""
    sys.stdout.write(f"{text}\n")
    sys.stdout.flush()


def console(text: str) -> None:
    """AC's in-game console: stdout too."""
    log(text)


def getCarState(car_id: int, channel: str, wheel: int | None = None) -> Any:
    return GAME.car_state(car_id, channel, wheel)


def getTrackName(car_id: int) -> str:
    return GAME.slow(GAME.track_name)


def getTrackConfiguration(car_id: int) -> str | int:
    return GAME.track_config


def getTrackLength(car_id: int) -> float:
    return GAME.track_length


def getCarsCount() -> int:
    return 1 + len(GAME.opponents)


def getCarName(car_id: int) -> str:
    return GAME.car_name if car_id < getCarsCount() else "-1"


def getDriverName(car_id: int) -> str:
    return f"driver {car_id}"


def getCarRealTimeLeaderboardPosition(car_id: int) -> int:
    return car_id


def getWindSpeed() -> float:
    return 0.0


def getWindDirection() -> float:
    return 0.0


def getLastSplits(car_id: int) -> list[int]:
    return [0, 0, 0]


def isCarInPitlane(car_id: int) -> int:
    return 0


def isCarInPit(car_id: int) -> int:
    return 0


def newApp(name: str) -> int:
    return 1


def setSize(window: int, width: int, height: int) -> None:
    return None


def ext_resetCar() -> None:
    GAME.reset_car()


def ext_takeAStepBack() -> None:
    GAME.reset_car()


def ext_isAltPressed() -> bool:
    return False


def ext_isButtonPressed(key: str) -> bool:
    return False
