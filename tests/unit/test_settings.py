"""Issue 11 item 2: the typed settings are the one source of the options, TOML keys and checks.

Walking every settings field of every command: its option is on the command line, parsing no
option gives the dataclass default, the same value given as an option and as a TOML key comes
out the same, and a bad value is refused by both with the same message. A few fields are also
checked against hand-written values (the README's defaults), so that a default changed in the
dataclass (and so everywhere at once) is still caught.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import pytest

from vt_offboard.cli import EXIT_CONFIG, _parser, main
from vt_offboard.config import (
    COMMANDS,
    DemoCommand,
    FlyCommand,
    LawSettings,
    LimitsSettings,
    ReplayCommand,
    Setting,
    SimulateCommand,
    command_settings,
    from_namespace,
    from_sources,
)
from vt_offboard.errors import ConfigError

POSITIONAL = {"replay": ["x.npz"]}


def _subparser(command: str) -> argparse.ArgumentParser:
    sub: Any = _parser()._subparsers._group_actions[0]  # type: ignore[union-attr]
    return sub.choices[command]  # type: ignore[no-any-return]


def _fields() -> list[tuple[str, str, Setting]]:
    return [
        (name, section, s)
        for name, cls in COMMANDS.items()
        for section, group in command_settings(cls).items()
        for s in group
        if not s.meta.positional
    ]


FIELDS = _fields()
IDS = [f"{c}-{s.name}" for c, _, s in FIELDS]


def _good(s: Setting) -> tuple[str | list[str] | None, Any, Any]:
    """A valid value that differs from the default: (command-line text, TOML value, typed)."""
    m = s.meta
    if s.kind == "flag":
        return None, True, True
    if s.kind == "choice":
        c = next((c for c in reversed(s.choices) if c != s.default), s.choices[0])
        return c, c, c
    if s.kind == "words":
        return ["hover"], "hover", ("hover",)
    if s.kind == "str":
        return "somewhere", "somewhere", "somewhere"

    def inside() -> float:
        if m.low is not None and m.high is not None:
            return m.low + 0.375 * (m.high - m.low)
        if m.low is not None:
            return m.low + 1.375
        return 1.375

    if s.kind == "floats":
        vals = [inside() + 0.25 * k for k in range(s.count)]
        return ",".join(map(repr, vals)), vals, tuple(vals)
    v = inside()
    if s.kind == "int":
        i = math.ceil(v)
        return str(i), i, i
    return repr(v), v, v


def _argv(command: str, s: Setting, text: str | list[str] | None) -> list[str]:
    head = [command, *POSITIONAL.get(command, [])]
    if isinstance(text, str):  # --opt=VALUE: a negative value is not read as an option
        return [*head, f"{s.option}={text}"]
    return [*head, s.option, *(text or [])]


@pytest.mark.parametrize(("command", "section", "s"), FIELDS, ids=IDS)
def test_every_setting_is_an_option_with_the_dataclass_default(
    command: str, section: str, s: Setting
) -> None:
    options = {o for a in _subparser(command)._actions for o in a.option_strings}
    assert s.option in options
    args = _parser().parse_args([command, *POSITIONAL.get(command, [])])
    got = getattr(from_namespace(args), section)
    assert getattr(got, s.name) == getattr(getattr(COMMANDS[command](), section), s.name)
    assert s.option in _subparser(command).format_help()


@pytest.mark.parametrize(("command", "section", "s"), FIELDS, ids=IDS)
def test_an_option_and_its_toml_key_give_the_same_value(
    command: str, section: str, s: Setting
) -> None:
    text, toml_value, typed = _good(s)
    cls = COMMANDS[command]
    by_cli = from_namespace(_parser().parse_args(_argv(command, s, text)))
    by_toml = from_sources(cls, {}, {s.name: toml_value})  # type: ignore[type-var]
    in_table = from_sources(cls, {}, {section: {s.name: toml_value}})  # type: ignore[type-var]
    for got in (by_cli, by_toml, in_table):
        assert getattr(getattr(got, section), s.name) == typed


def _bad(s: Setting) -> tuple[str, Any] | None:
    """A well-typed value the setting refuses: (command-line text, TOML value)."""
    m = s.meta
    if s.kind == "choice":
        return "nonsense", "nonsense"
    if s.kind == "int":
        if m.high is None:
            return None
        return str(int(m.high) + 1), int(m.high) + 1
    if s.kind not in ("float", "floats"):
        return None
    if m.high is not None:
        v = m.high + 1.0
    elif m.low is not None:
        v = m.low - 1.0
    else:
        v = math.nan  # no interval: only finiteness
    if s.kind == "floats":
        if math.isnan(v):
            return None  # "nan" in a list is refused by the reader already (parse_floats)
        return ",".join([repr(v)] * s.count), [v] * s.count
    return repr(v), v


BAD = [(c, sec, s) for c, sec, s in FIELDS if _bad(s) is not None]


@pytest.mark.parametrize(("command", "section", "s"), BAD, ids=[f"{c}-{s.name}" for c, _, s in BAD])
def test_a_bad_value_is_refused_by_both_paths_with_the_same_message(
    command: str, section: str, s: Setting
) -> None:
    bad = _bad(s)
    assert bad is not None
    text, toml_value = bad
    cls = COMMANDS[command]
    with pytest.raises(ConfigError) as by_cli:
        from_namespace(_parser().parse_args(_argv(command, s, text)))
    with pytest.raises(ConfigError) as by_toml:
        from_sources(cls, {}, {s.name: toml_value}, "f.toml")  # type: ignore[type-var]
    assert s.option in str(by_cli.value)
    assert str(by_toml.value) == f"f.toml: {s.name}: {by_cli.value}"
    # and building the group in code refuses it too
    group = type(getattr(cls(), section))
    typed = tuple(toml_value) if s.kind == "floats" else toml_value
    with pytest.raises(ConfigError, match=s.option):
        group(**{s.name: typed})


# -- hand-written expectations ---------------------------------------------------------------------
def test_the_documented_defaults() -> None:
    sim, fly, demo = SimulateCommand(), FlyCommand(), DemoCommand()
    assert (sim.run.duration, sim.run.dt, sim.law.preset, sim.law.gravity) == (
        20.0,
        0.005,
        "paper",
        9.81,
    )
    assert (fly.flight.duration, fly.flight.rate_hz, fly.link.connect) == (
        20.0,
        100.0,
        "udpin:0.0.0.0:14540",
    )
    assert (fly.law.preset, fly.law.gravity, fly.flight.arm) == ("flight", 9.80665, False)
    assert (fly.limits.stale_s, fly.limits.tilt_max_deg, fly.limits.fence_down_m) == (
        0.2,
        45.0,
        2.0,
    )
    assert (demo.flight.autopilot, demo.flight.log_dir, demo.flight.wait_landed) == (
        "px4",
        "out/demo",
        True,
    )
    assert demo.flight.arm and demo.demo.speedup == 2.0
    assert ReplayCommand().replay.rate_hz == 50.0


def test_toml_values_by_hand(tmp_path: Path) -> None:
    cfg = from_sources(
        FlyCommand,
        {},
        {
            "gains_xy": [2, 2.5, 1, 1],
            "vtheta-k": 30,
            "log": "out/x",
            "limits": {"fence_down": 3, "stale-s": 0.3},
            "trajectory": ["waypoints", "r.txt"],
        },
    )
    assert cfg.law.gains_xy == (2.0, 2.5, 1.0, 1.0)
    assert cfg.law.vtheta_k == 30.0
    assert cfg.flight.log_dir == "out/x"
    assert cfg.trajectory.trajectory == ("waypoints", "r.txt")
    limits = cfg.fly_config().limits
    assert (limits.fence_down_m, limits.stale_s) == (3.0, 0.3)  # fence_down reaches the bridge


def test_the_command_line_overrides_the_toml_file() -> None:
    cfg = from_sources(FlyCommand, {"duration": "7", "arm": True}, {"duration": 5, "rate_hz": 50})
    assert (cfg.flight.duration, cfg.flight.rate_hz, cfg.flight.arm) == (7.0, 50.0, True)


@pytest.mark.parametrize(
    ("toml", "words"),
    [
        ("durration = 3", "unknown setting 'durration' for 'fly'"),
        ("[limits]\nfence_dwn = 3", "unknown setting 'fence_dwn' in [limits] for 'fly'"),
        ("[law]\nduration = 3", "unknown setting 'duration' in [law] for 'fly'"),
        ("[bogus]\nx = 1", "unknown setting 'bogus' for 'fly'"),
        ("[limits]\nstale_s = true", "[limits] stale_s: expected a number, got True"),
        ("stale_s = 5", "stale_s: --stale-s must be in (0, 2] s, got 5"),
    ],
)
def test_a_bad_toml_file_names_the_key_and_the_section(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], toml: str, words: str
) -> None:
    cfg = tmp_path / "fly.toml"
    cfg.write_text(toml + "\n")
    assert main(["fly", "--config", str(cfg), "--connect", "udpout:127.0.0.1:9"]) == EXIT_CONFIG
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0] and "fly.toml" in err[0], err


def test_demo_has_no_arm_option_and_no_arm_key() -> None:
    assert "--arm" not in _subparser("demo").format_help()
    with pytest.raises(ConfigError, match="unknown setting 'arm' for 'demo'"):
        from_sources(DemoCommand, {}, {"arm": False})


def test_law_settings_built_in_code_are_checked_too() -> None:
    with pytest.raises(ConfigError, match=r"--k-theta must be in \(0, 1000\], got -1"):
        LawSettings(k_theta=-1.0)
    with pytest.raises(ConfigError, match="--fence-xy must be in"):
        LimitsSettings(fence_xy_m=0.0)


def test_link_security_comes_from_the_toml_link_table_as_from_the_options(tmp_path: Path) -> None:
    key = bytes(range(1, 33))
    key_file = tmp_path / "key.hex"
    key_file.write_text(key.hex() + "\n")
    key_file.chmod(0o600)
    toml = {"link": {"signing_key": str(key_file), "setup_signing": True, "target_system": 7}}
    by_toml = from_sources(FlyCommand, {}, toml).fly_config().security
    argv = ["fly", f"--signing-key={key_file}", "--setup-signing", "--target-system=7"]
    by_cli = from_namespace(_parser().parse_args(argv)).fly_config().security  # type: ignore[union-attr]
    for sec in (by_toml, by_cli):
        assert (sec.signing_key, sec.setup_signing, sec.target_system) == (key, True, 7)
    assert key.hex() not in repr(by_toml)  # the key never shows in a repr
    with pytest.raises(ConfigError, match="--setup-signing needs --signing-key"):
        from_sources(FlyCommand, {}, {"link": {"setup_signing": True}}).fly_config()
    with pytest.raises(ConfigError, match="--target-system must be in"):
        from_sources(FlyCommand, {}, {"target_system": 256})
