"""TOML settings are checked as strictly as the command line: a wrong type is an exit 2.

Before, argparse took TOML values as defaults unconverted: ``arm = "false"`` (a non-empty
string) armed the vehicle and ``duration = true`` flew 1 s. No socket is opened: every case is
refused while the settings are read.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from vt_offboard.cli import EXIT_CONFIG, main
from vt_offboard.config import FlyCommand, Setting, command_settings, from_toml


@pytest.mark.parametrize(
    ("toml", "why"),
    [
        ('arm = "false"', "must be true or false"),
        ("arm = 1", "must be true or false"),
        ("duration = true", "expected a number"),
        ('duration = "20"', "expected a number, got the string"),
        ("duration = [1, 2]", "duration"),
        ("rate_hz = {x = 1}", "expected a number"),
        ("gains_xy = 5", "expected text like"),
        ('gains_xy = [0.5, "a", 0.5, 0.5]', "expected numbers"),
        ("trajectory = 5", "must be a name"),
        ('on_exit = "crash"', "must be one of land, hold"),
        ('autopilot = "betaflight"', "must be one of"),
    ],
)
def test_a_wrongly_typed_toml_setting_is_a_configuration_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], toml: str, why: str
) -> None:
    cfg = tmp_path / "fly.toml"
    cfg.write_text(toml + "\n")
    rc = main(["fly", "--config", str(cfg), "--connect", "udpout:127.0.0.1:9"])
    assert rc == EXIT_CONFIG
    err = capsys.readouterr().err
    assert why in err
    assert "Traceback" not in err


def _fly_setting(name: str) -> Setting:
    return next(
        s for group in command_settings(FlyCommand).values() for s in group if s.name == name
    )


def test_well_typed_toml_values_come_through_as_the_command_line_would_give_them() -> None:
    def read(name: str, value: object) -> object:
        return from_toml(_fly_setting(name), value, "f")

    assert read("arm", True) is True
    assert read("arm", False) is False
    assert read("duration", 12) == 12.0
    assert isinstance(read("duration", 12), float)
    assert read("gains_xy", [2, 2.5, 1, 1]) == (2.0, 2.5, 1.0, 1.0)
    assert read("gains_xy", "2,2.5,1,1") == (2.0, 2.5, 1.0, 1.0)
    assert read("trajectory", "hover") == ("hover",)
    assert read("on_exit", "hold") == "hold"
