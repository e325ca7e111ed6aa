"""Issue 22 items 2 and 5: every command's ``--help`` reads as a user writes values (no Python
reprs, the defaults that apply), and every bad input is one line naming the option and its exit
code (2), with nothing started. In-process: ``main`` returns the code (argparse's SystemExit is
caught), stdout and stderr are captured."""

from __future__ import annotations

import re
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from sitl_mock import cli as mock_cli
from vt_offboard import cli as vt_cli

#: what only a Python repr or a doubled default leaves in a help text
ARTEFACTS = re.compile(r"default: [(\[]|None\)|True\)|False\)|default: None|\(\)")


def artefacts(text: str) -> list[str]:
    """The repr artefacts in a help text, and the lines that say their default twice (one line
    per option: COLUMNS is wide)."""
    found = [m.group(0) for m in ARTEFACTS.finditer(text)]
    return found + [ln for ln in text.splitlines() if ln.count("default:") > 1]


def test_the_artefact_check_finds_planted_reprs() -> None:
    assert artefacts("--wind N,E,D  mean wind (default: (0.0, 0.0, 0.0))") == ["default: ("]
    assert artefacts("--vehicle FILE  x (default: PX4 SIH) (default: None)") != []
    assert artefacts("--x  y (default: True)") == ["True)"]
    assert artefacts("--wind N,E,D  mean wind (m/s; default: 0,0,0)") == []


def _run(main: Callable[[list[str]], int], argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # --help, --version and argparse's own errors exit
        return int(exc.code or 0)


HELPS = [
    ("simulate", vt_cli.main, ["simulate", "--help"]),
    ("fly", vt_cli.main, ["fly", "--help"]),
    ("demo", vt_cli.main, ["demo", "--help"]),
    ("replay", vt_cli.main, ["replay", "--help"]),
    ("campaign", vt_cli.main, ["campaign", "--help"]),
    ("shadow", vt_cli.main, ["shadow", "--help"]),
    ("top", vt_cli.main, ["--help"]),
    ("sitl-mock", mock_cli.main, ["--help"]),
]


@pytest.mark.parametrize(("main", "argv"), [h[1:] for h in HELPS], ids=[h[0] for h in HELPS])
def test_every_help_exits_0_with_defaults_as_a_user_writes_them(
    main: Callable[[list[str]], int],
    argv: list[str],
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("COLUMNS", "2000")  # one line per option: nothing split by wrapping
    assert _run(main, argv) == 0
    out = capsys.readouterr().out
    assert "usage:" in out
    assert artefacts(out) == [], out


def _help(
    main: Callable[[list[str]], int], argv: list[str], capsys: pytest.CaptureFixture[str]
) -> str:
    assert _run(main, [*argv, "--help"]) == 0
    return capsys.readouterr().out


def _line(text: str, option: str) -> str:
    """The option's help: its line, and the next when argparse put the help there."""
    lines = text.splitlines()
    (i,) = [k for k, ln in enumerate(lines) if ln.strip().startswith(option)]
    if lines[i].strip() == option:
        return lines[i] + lines[i + 1]
    return lines[i]


def test_the_help_shows_the_defaults_that_apply(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("COLUMNS", "2000")
    fly = _help(vt_cli.main, ["fly"], capsys)
    assert "default: 40" in _line(fly, "--vtheta-k VTHETA_K")  # the flight preset's, fly's own
    assert "default: 5" in _line(fly, "--k-theta K_THETA")
    assert "paper:" not in fly
    assert "default: paper" in _line(fly, "--trajectory NAME [FILE ...]")
    assert "scenario" not in _line(fly, "--trajectory NAME [FILE ...]")
    assert "default: 0.5" in _line(fly, "--drag-per-mass K_D")
    assert "default: 2" in _line(fly, "--drag-max K_MAX")
    sim = _help(vt_cli.main, ["simulate"], capsys)
    assert "default: 5" in _line(sim, "--vtheta-k VTHETA_K")  # the paper preset's
    assert "default: 2" in _line(sim, "--k-theta K_THETA")
    assert "the scenario's (paper)" in _line(sim, "--trajectory NAME [FILE ...]")
    demo = _help(vt_cli.main, ["demo"], capsys)
    assert "in-process" not in demo
    assert "in its own process" in demo
    mock = _help(mock_cli.main, [], capsys)
    assert "default: 0,0,0" in _line(mock, "--wind N,E,D")
    assert "in [1, 255]" in _line(mock, "--sysid SYSID")
    assert _line(mock, "--vehicle FILE").count("default:") == 1


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    assert _run(vt_cli.main, ["--version"]) == 0
    assert re.fullmatch(r"vt-offboard \d+\.\d+\.\d+\n", capsys.readouterr().out)
    assert _run(mock_cli.main, ["--version"]) == 0
    assert re.fullmatch(r"sitl-mock \d+\.\d+\.\d+\n", capsys.readouterr().out)


# -- bad input: one line naming the option, exit 2, nothing started ----------------------------
MOCK = ["--bind", "127.0.0.1:0", "--no-target", "--duration", "0.3"]  # a regression ends soon

# (id, argv after MOCK ({tmp}: a directory, {zero}: an all-zero key file), the line's words)
MOCK_CASES = [
    ("sysid-minus-1", ["--sysid", "-1"], "--sysid must be in [1, 255], got -1"),
    ("sysid-huge", ["--sysid", "9" * 30], "--sysid must be in [1, 255]"),
    ("yaw-nan", ["--yaw-deg", "nan"], "--yaw-deg must be in [-360, 360] deg, got nan"),
    ("yaw-inf", ["--yaw-deg", "inf"], "--yaw-deg must be in [-360, 360] deg, got inf"),
    ("gusts-1e308", ["--gusts", "1e308"], "--gusts must be in [0, 50] m/s, got 1e+308"),
    ("gusts-nan", ["--gusts", "nan"], "--gusts must be in [0, 50] m/s, got nan"),
    ("gusts-inf", ["--gusts", "inf"], "--gusts must be in [0, 50] m/s, got inf"),
    ("physics-1e308", ["--physics-hz", "1e308"], "--physics-hz must be in [400, 20000] Hz"),
    ("physics-half", ["--physics-hz", "400.5"], "--physics-hz must be a whole number"),
    ("latency-nan", ["--latency-ms", "nan"], "--latency-ms must be in [0, 5000] ms, got nan"),
    ("latency-inf", ["--latency-ms", "inf"], "--latency-ms must be in [0, 5000] ms, got inf"),
    ("wind-nan", ["--wind", "nan,0,0"], "--wind: expected 3 finite comma-separated numbers"),
    ("wind-inf", ["--wind", "0,inf,0"], "--wind: expected 3 finite comma-separated numbers"),
    ("wind-1e308", ["--wind", "1e308,0,0"], "--wind must be in [-100, 100] m/s, got 1e+308"),
    ("stats-json-dir", ["--stats-json", "{tmp}"], "--stats-json {tmp}: is a directory"),
    ("truth-log-dir", ["--truth-log", "{tmp}"], "--truth-log {tmp}: is a directory"),
    ("truth-log-no-dir", ["--truth-log", "{tmp}/no/t.csv"], "--truth-log {tmp}/no/t.csv: no dir"),
    ("zero-key", ["--signing-key", "{zero}"], "--signing-key {zero}: an all-zero key"),
    ("speedup-inf", ["--speedup", "inf"], "--speedup must be in (0, 1000], got inf"),
    ("seed-minus-1", ["--seed", "-1"], "--seed must be in [0, 4294967295], got -1"),
    ("drag-nan", ["--drag", "nan"], "--drag must be in [0, 100] N per m/s, got nan"),
    ("timeout-0", ["--lockstep-timeout-s", "0"], "--lockstep-timeout-s must be in (0, 3600] s"),
    ("baud-0", ["--baud", "0"], "--baud must be in [300, 4000000] bit/s, got 0"),
    ("fifo-0", ["--radio-fifo-bytes", "0"], "--radio-fifo-bytes must be in [1, 1048576] B"),
    ("battery-nan", ["--battery-pct", "nan"], "--battery-pct must be in [0, 100] percent"),
    ("drain-inf", ["--battery-drain-s", "inf"], "--battery-drain-s must be in (0, 10000000] s"),
    ("ekf-inf", ["--ekf-fail-at", "inf"], "--ekf-fail-at must be in [0, 10000000] s, got inf"),
    ("gps-9", ["--gps-fix", "9"], "--gps-fix must be in [0, 8], got 9"),
    ("duration-inf", ["--duration", "inf"], "--duration must be in [0, 10000000] s, got inf"),
    ("target-port-0", ["--target", "127.0.0.1:0"], "--target: port 0 out of range (1..65535)"),
    (
        "config-key",
        ["--config", "{toml}"],
        "{toml}: gusts: --gusts must be in [0, 50] m/s, got 1e+300",
    ),
]


def _fill(words: list[str] | str, tmp: Path) -> list[str] | str:
    zero = tmp / "zero.key"
    zero.write_bytes(bytes(32))
    toml = tmp / "mock.toml"
    toml.write_text("gusts = 1e300\n", encoding="utf-8")
    subs = {"{tmp}": str(tmp), "{zero}": str(zero), "{toml}": str(toml)}

    def one(w: str) -> str:
        for k, v in subs.items():
            w = w.replace(k, v)
        return w

    return one(words) if isinstance(words, str) else [one(w) for w in words]


@pytest.mark.parametrize(
    ("argv", "words"), [c[1:] for c in MOCK_CASES], ids=[c[0] for c in MOCK_CASES]
)
def test_a_bad_mock_option_is_one_line_and_exit_2_and_nothing_starts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], words: str
) -> None:
    rc = _run(mock_cli.main, [*MOCK, *_fill(argv, tmp_path)])
    out, err = capsys.readouterr()
    assert rc == 2, err
    assert "Traceback" not in err
    assert err.count("\n") == 1, err
    assert err.startswith("sitl-mock: ")
    assert _fill(words, tmp_path) in err, err
    assert "sitl-mock (" not in out, "the mock started"


SIM = ["simulate", "--no-plots", "--duration", "0.2", "--out", "{tmp}/sim"]

# (id, argv, exit code, the one vt-offboard line's words ("WARNING" lines for warnings))
VT_CASES = [
    ("simulate-out-file", ["simulate", "--out", "{file}"], 2, "--out {file}: a file of that name"),
    ("replay-out-file", ["replay", "x.npz", "--out", "{file}"], 2, "--out {file}: a file of that"),
    ("campaign-out-file", ["campaign", "--out", "{file}"], 2, "--out {file}: a file of that name"),
    ("out-under-a-file", [*SIM[:-1], "{file}/sub"], 2, "--out {file}/sub: cannot make the dir"),
    ("fly-bogus", ["fly", "--connect", "bogus"], 2, "connection 'bogus': not a known form"),
    ("fly-no-port", ["fly", "--connect", "udpin:host"], 2, "'udpin:host': no port"),
    ("fly-port-abc", ["fly", "--connect", "tcp:h:abc"], 2, "port 'abc' is not a number"),
    ("fly-udp-99999", ["fly", "--connect", "udp://:99999"], 2, "port 99999 out of range"),
    ("fly-a-file", ["fly", "--connect", "{file}"], 2, "is not a character device"),
    ("v-and-q", ["simulate", "-v", "-q"], 2, "-v and -q say opposite things"),
]


@pytest.mark.parametrize(
    ("argv", "code", "words"), [c[1:] for c in VT_CASES], ids=[c[0] for c in VT_CASES]
)
def test_a_bad_vt_offboard_input_is_one_line_and_its_exit_code(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], code: int, words: str
) -> None:
    file = tmp_path / "afile"
    file.write_text("x", encoding="utf-8")
    fill = {"{tmp}": str(tmp_path), "{file}": str(file)}

    def one(w: str) -> str:
        for k, v in fill.items():
            w = w.replace(k, v)
        return w

    rc = _run(vt_cli.main, [one(a) for a in argv])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("vt-offboard")]
    assert rc == code, err
    assert "Traceback" not in err
    assert "Errno" not in err
    assert len(lines) == 1, err
    assert one(words) in lines[0], lines[0]
    assert file.read_text(encoding="utf-8") == "x"


WARNS = [
    (
        "waypoints-without-trajectory",
        [*SIM, "--waypoints", "{tmp}/w.txt"],
        "--waypoints",
        "'paper'",
    ),
    ("altitude-for-paper", [*SIM, "--altitude", "3"], "--altitude", "'paper'"),
    ("radius-for-hover", [*SIM, "--trajectory", "hover", "--radius", "2"], "--radius", "'hover'"),
]


@pytest.mark.parametrize(
    ("argv", "option", "route"), [w[1:] for w in WARNS], ids=[w[0] for w in WARNS]
)
def test_an_option_the_route_does_not_read_is_warned_of(
    tmp_path: Path,
    caplog: pytest.LogCaptureFixture,
    capsys: pytest.CaptureFixture[str],
    argv: list[str],
    option: str,
    route: str,
) -> None:
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert vt_cli.main(argv) == 0
    said = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(said) == 1, said
    assert said[0].startswith(f"{option} does not apply to trajectory {route}"), said
    capsys.readouterr()


def test_an_option_the_route_reads_is_not_warned_of(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [*SIM, "--trajectory", "hover", "--altitude", "2"]
    assert vt_cli.main([a.replace("{tmp}", str(tmp_path)) for a in argv]) == 0
    assert [r for r in caplog.records if r.levelname == "WARNING"] == []
    capsys.readouterr()


def test_q_makes_the_log_quieter_and_v_louder(tmp_path: Path) -> None:
    """In a subprocess: logging.basicConfig acts once per process."""
    import subprocess

    def level(*flags: str) -> str:
        code = (
            "import logging, sys; from vt_offboard import cli; "
            "cli._cmd_simulate = lambda a: 0; "
            f"cli.main({[*flags, 'simulate']!r}); "
            "print(logging.getLevelName(logging.getLogger().level))"
        )
        done = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
        )
        return done.stdout.strip()

    assert level() == "INFO"
    assert level("-q") == "WARNING"
    assert level("-v") == "DEBUG"
