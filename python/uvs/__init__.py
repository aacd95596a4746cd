"""uvs: uncalibrated visual servoing of robot arms (Rust core, Python front)."""

from uvs import gen3, identification, leite, robots, scenarios, wang_liu
from uvs._core import __version__
from uvs.control import (
    ControllerError,
    IbvsController,
    LeiteController,
    RunInterrupted,
    ScenarioController,
    WangLiuController,
    run_rust,
)
from uvs.identification import identify
from uvs.robot import Robot

__all__ = [
    "__version__",
    "ControllerError",
    "gen3",
    "identification",
    "identify",
    "leite",
    "robots",
    "scenarios",
    "wang_liu",
    "IbvsController",
    "LeiteController",
    "Robot",
    "RunInterrupted",
    "ScenarioController",
    "WangLiuController",
    "run_rust",
]
