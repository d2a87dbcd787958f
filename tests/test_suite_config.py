"""How the suite's scenarios are drawn and run (rwoa.bench.suite_config)."""

from __future__ import annotations

import json

import pytest

from rwoa.bench.suite_config import SuiteConfig
from rwoa.errors import InvalidInput


def test_config_validates_and_quick_shortens():
    for changes in (
        {"duration_s": -1.0},
        {"physics_rate_hz": 250.0},
        {"physics_rate_hz": 550.0},
        {"obstacle_count": (0, 5)},
        {"semi_axis_m": (0.3, 0.1)},
        {"static_probability": 1.5},
        {"robot": "talos_left_arm"},
        {"start_spread_rad": (0.1,) * 6},
        {"min_contact_time_s": 7.0},
    ):
        with pytest.raises(InvalidInput):
            SuiteConfig(**changes)
    quick = SuiteConfig.quick()
    assert quick.duration_s == 3.0 and quick.ds_gain == 2.0
    assert SuiteConfig.quick(physics_rate_hz=1000.0).physics_rate_hz == 1000.0
    assert json.loads(json.dumps(SuiteConfig().to_dict()))["semi_axis_m"] == [0.05, 0.25]
