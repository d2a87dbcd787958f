"""Which generator draws a suite scenario: :func:`draw_scenario` by ``SuiteConfig.family``.

``default``: :func:`rwoa.bench.generate.generate_scenario`; ``human``:
:func:`rwoa.bench.human.generate_human_scenario` (which builds on the default family's
start/target draw and checks, so the default generator cannot import it: this module
chooses between them).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rwoa.bench.generate import GeneratedScenario, generate_scenario
from rwoa.bench.human import generate_human_scenario
from rwoa.bench.suite_config import SuiteConfig

if TYPE_CHECKING:
    from rwoa.robot.model import RobotModel


def draw_scenario(
    robot: RobotModel, seed: int, index: int, config: SuiteConfig | None = None
) -> GeneratedScenario:
    """Scenario ``index`` of ``seed`` of ``config.family`` (default: ``SuiteConfig()``,
    the default family); ``robot`` is the Panda."""
    config = SuiteConfig() if config is None else config
    if config.family == "human":
        return generate_human_scenario(robot, seed, index, config)
    return generate_scenario(robot, seed, index, config)


__all__ = ["draw_scenario"]
