"""``emcon-companion --config FILE.toml``: every option from the file, the command line over it,
an unknown key or a bad value exits 2 naming the key and the file, before anything opens."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from companion.cli import build_parser, config_from_args
from companion.cli import main as cli_main
from companion.config_file import (
    ConfigFileError,
    file_defaults,
    parse_with_config,
    read_config_file,
)
from companion.preflight import build_check_parser

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[2]
BASE = (
    'uav = 3\nmavlink = "tcp:127.0.0.1:5790"\nrun = "demo"\n'
    'zenoh-connect = ["tcp/127.0.0.1:7447"]\n'
)


def _toml_value(action: argparse.Action) -> tuple[str, object]:
    """A TOML literal for ``action`` and the value argparse should end up with."""
    if isinstance(action, argparse._StoreTrueAction):
        return "true", True
    if action.choices is not None:
        choice = sorted(action.choices, key=str)[-1]
        return f'"{choice}"', choice
    if isinstance(action, argparse._AppendAction):
        return '["tcp/10.0.0.1:7447", "tcp/10.0.0.2:7447"]', [
            "tcp/10.0.0.1:7447",
            "tcp/10.0.0.2:7447",
        ]
    if action.type is int:
        return "7", 7
    if action.type is float:
        return "2.5", 2.5
    if action.type is Path:
        return '"/etc/emcon/some.file"', Path("/etc/emcon/some.file")
    return '"xyz"', "xyz"


@pytest.mark.parametrize("which", ["daemon", "check"])
def test_every_option_is_settable_from_the_file(tmp_path: Path, which: str) -> None:
    parser = build_parser() if which == "daemon" else build_check_parser()
    actions = [
        a
        for a in parser._actions
        if a.option_strings
        and a.dest not in ("help", "config")
        and a.option_strings[-1][:2] == "--"
    ]
    assert len(actions) >= 40
    lines, want = [], {}
    for a in actions:
        key = next(o for o in a.option_strings if o.startswith("--"))[2:]
        literal, value = _toml_value(a)
        lines.append(f"{key} = {literal}")
        want[a.dest] = value
    path = tmp_path / "all.toml"
    path.write_text("\n".join(lines) + "\n")
    ns, got_path, from_file = parse_with_config(parser, ["--config", str(path)])
    assert got_path == path
    for dest, value in want.items():
        assert getattr(ns, dest) == value, dest
    assert set(from_file) == set(want)


def test_the_command_line_overrides_the_file(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text(BASE + 'stream-rate-hz = 8\nsigning_key = "keys/signing.key"\n')
    ns, _, from_file = parse_with_config(
        build_parser(), ["--config", str(path), "--stream-rate-hz", "5", "--uav", "4"]
    )
    assert ns.stream_rate_hz == 5.0 and ns.uav == 4 and ns.run == "demo"
    assert ns.signing_key == tmp_path / "keys" / "signing.key"  # relative to the file
    assert "stream_rate_hz" not in from_file and "run" in from_file
    cfg = config_from_args(argparse.Namespace(**{**vars(ns), "signing_key": None}))
    assert cfg.uav == 4 and cfg.zenoh_connect == ("tcp/127.0.0.1:7447",)


@pytest.mark.parametrize(
    ("text", "key", "why"),
    [
        ("bogus-key = 1\n", "bogus-key", "unknown key"),
        ("[companion]\nuav = 3\n", "companion", "unknown key"),
        ('stream-rate-hz = "fast"\n', "stream-rate-hz", "expected a number"),
        ("grid-w = 2.5\n", "grid-w", "expected an integer"),
        ('explore = "sideways"\n', "explore", "is not one of"),
        ("zenoh-config = 3\n", "zenoh-config", "expected a file path"),
        ('config = "other.toml"\n', "config", "cannot be set"),
    ],
)
def test_bad_keys_and_values_name_the_key(tmp_path: Path, text: str, key: str, why: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigFileError) as info:
        file_defaults(build_parser(), path, read_config_file(path))
    assert info.value.key == key and why in str(info.value) and str(path) in str(info.value)


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "companion.cli", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=30,
    )


def test_unknown_key_and_bad_value_exit_2_before_anything_opens(tmp_path: Path) -> None:
    unknown = tmp_path / "unknown.toml"
    # the endpoints point at nothing: a companion that opened anything would wait, not exit
    unknown.write_text(BASE + "stream-rate = 4\n")
    t0 = time.monotonic()
    res = _run("--config", str(unknown))
    assert res.returncode == 2, res.stderr
    assert f"{unknown}: key 'stream-rate': unknown key" in res.stderr
    assert "usage:" not in res.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text(BASE + "stream-rate-hz = -1\n")
    res = _run("--config", str(bad))
    assert res.returncode == 2
    assert f"{bad}: key 'stream-rate-hz': stream_rate_hz must be finite and > 0" in res.stderr
    notoml = tmp_path / "not.toml"
    notoml.write_text("uav = = 3\n")
    res = _run("--config", str(notoml))
    assert res.returncode == 2 and f"{notoml}: not TOML" in res.stderr
    res = _run("check", "--config", str(unknown))
    assert res.returncode == 2 and "key 'stream-rate': unknown key" in res.stderr
    assert time.monotonic() - t0 < 20


def _main(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """``emcon-companion ARGS`` in this process (the exit status, stdout, stderr)."""
    try:
        code = cli_main(list(args))
    except SystemExit as exc:
        code = int(exc.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_a_missing_serial_device_or_bad_baud_exits_2_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["--uav", "3", "--run", "demo", "--zenoh-connect", "tcp/127.0.0.1:9"]
    code, _, err = _main(capsys, *base, "--mavlink", f"serial:{tmp_path}/ttyGONE:921600")
    assert code == 2 and f"{tmp_path}/ttyGONE: no such device" in err
    code, _, err = _main(capsys, *base, "--mavlink", "serial:/dev/ttyAMA0:12345")
    assert code == 2 and "baud rate 12345" in err
    path = tmp_path / "c.toml"
    path.write_text(BASE.replace("tcp:127.0.0.1:5790", "serial:/dev/ttyAMA0:12345"))
    code, _, err = _main(capsys, "--config", str(path))
    assert code == 2 and f"{path}: key 'mavlink'" in err
    path.write_text(BASE + "grid-w = 1.5\n")
    code, _, err = _main(capsys, "check", "--config", str(path))
    assert code == 2 and f"{path}: key 'grid-w': expected an integer" in err


def test_log_to_stdout_writes_the_json_lines_there(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = _main(
        capsys,
        "--uav", "3", "--run", "demo", "--zenoh-connect", "tcp/127.0.0.1:9",
        "--mavlink", f"serial:{tmp_path}/ttyGONE", "--log-to", "stdout",
    )  # fmt: skip
    assert code == 2
    line = json.loads(out.splitlines()[0])
    assert line["event"] == "bad_arguments" and "ttyGONE" in line["error"]
    assert '"event"' not in err


def test_the_example_config_parses(tmp_path: Path) -> None:
    example = ROOT / "docs" / "companion.example.toml"
    ns, _, _ = parse_with_config(build_parser(), ["--config", str(example)])
    assert ns.mavlink.startswith("serial:") and ns.log_to == "stdout"
