"""The deployment kit in docs/deploy: each file checked with the tool that reads it where this
machine has one (systemd-analyze, systemd-escape, sh, configparser, the CLI's own parser), and
the files agreeing with each other (ports, bauds, device names)."""

from __future__ import annotations

import configparser
import importlib.util
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from payload_ctrl import cli

KIT = Path(__file__).resolve().parents[2] / "docs" / "deploy"
UNIT = KIT / "payload-ctrl.service"


def unit_values(key: str) -> list[str]:
    lines = UNIT.read_text().splitlines()
    return [line.split("=", 1)[1] for line in lines if line.startswith(f"{key}=")]


def unit_value(key: str) -> str:
    values = unit_values(key)
    assert len(values) == 1, key
    return values[0]


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="no systemd-analyze here")
def test_the_unit_passes_systemd_analyze_verify(tmp_path: Path) -> None:
    installed = Path(sys.executable).parent / "payload-ctrl"
    text = UNIT.read_text().replace("/opt/payload-ctrl/.venv/bin/payload-ctrl", str(installed))
    unit = tmp_path / "payload-ctrl.service"
    unit.write_text(text)
    out = subprocess.run(
        ["systemd-analyze", "verify", str(unit)], capture_output=True, text=True, check=False
    )
    assert out.returncode == 0, out.stderr
    assert out.stderr.strip() == "", out.stderr  # no key it ignores, no warning


def test_the_unit_has_the_restart_policy_affinity_and_directories() -> None:
    assert unit_value("Restart") == "on-failure"
    assert unit_value("CPUAffinity") == "3"
    assert unit_value("LogsDirectory") == "payload-ctrl"
    assert unit_value("SupplementaryGroups") == "dialout"
    assert "dev-payload\\x2dboard.device" in " ".join(unit_values("After"))


def test_the_units_command_line_is_one_the_cli_takes(tmp_path: Path) -> None:
    argv = shlex.split(unit_value("ExecStart"))[1:]
    assert argv[0] == "run"
    # the paths of the Pi do not exist here: the same flags with this machine's
    argv[argv.index("--log") + 1] = str(tmp_path / "flight")
    config = tmp_path / "payload-ctrl.toml"
    config.write_text("")
    argv[argv.index("--config") + 1] = str(config)
    args = cli.build_parser().parse_args(argv)
    assert args.board == "/dev/payload-board"
    assert unit_value("WorkingDirectory") == str(Path(unit_value("ExecStart").split()[3]).parent)


@pytest.mark.skipif(shutil.which("systemd-escape") is None, reason="no systemd-escape here")
def test_the_udev_symlink_is_the_device_the_unit_binds_to() -> None:
    rules = (KIT / "99-payload-board.rules").read_text()
    links = set(re.findall(r'SYMLINK\+="([^"]+)"', rules))
    assert links == {"payload-board"}
    device = subprocess.run(
        ["systemd-escape", "--path", "--suffix=device", "/dev/payload-board"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    assert unit_value("BindsTo") == device


UDEV_KEYS = {"ACTION", "SUBSYSTEM", "DRIVER", "ATTRS", "ATTR", "SYMLINK", "GROUP", "MODE", "TAG"}


def test_every_udev_rule_is_well_formed() -> None:
    pair = re.compile(r'^([A-Z]+)(\{[A-Za-z_]+\})?(==|!=|\+=|=)"[^"]*"$')
    rules = [
        line
        for line in (KIT / "99-payload-board.rules").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]
    assert len(rules) == 3
    for rule in rules:
        for item in (part.strip() for part in rule.split(",")):
            match = pair.match(item)
            assert match, item
            assert match.group(1) in UDEV_KEYS, item
        if "SYMLINK" in rule:
            assert 'TAG+="systemd"' in rule and 'GROUP="dialout"' in rule


def test_router_mavproxy_and_autopilot_agree_on_ports_and_baud() -> None:
    router = configparser.ConfigParser()
    router.read(KIT / "mavlink-router.conf")
    assert router["UdpEndpoint payload-ctrl"]["Port"] == "14560"
    assert router["UdpEndpoint payload-ctrl"]["Mode"] == "Normal"
    baud = router["UartEndpoint autopilot"]["Baud"]
    mavproxy = (KIT / "mavproxy.sh").read_text()
    assert f"--master=/dev/ttyAMA0,{baud}" in mavproxy
    assert "--out=udp:127.0.0.1:14560" in mavproxy
    ardupilot = dict(
        line.split(None, 1)
        for line in (KIT / "ardupilot.param").read_text().splitlines()
        if line and not line.startswith("#")
    )
    assert int(ardupilot["SERIAL2_BAUD"]) * 1000 == int(baud) - 600  # ArduPilot's 921 = 921600
    px4 = {
        fields[2]: fields[3]
        for fields in (line.split("\t") for line in (KIT / "px4.params").read_text().splitlines())
        if len(fields) == 5 and not fields[0].startswith("#")
    }
    assert px4["SER_TEL2_BAUD"] == baud
    assert ardupilot["GRIP_ENABLE"].strip() == "0"


def test_parameter_files_hold_names_an_autopilot_can_have() -> None:
    names = [
        line.split()[0]
        for line in (KIT / "ardupilot.param").read_text().splitlines()
        if line and not line.startswith("#")
    ]
    names += [
        line.split("\t")[2]
        for line in (KIT / "px4.params").read_text().splitlines()
        if line and not line.startswith("#")
    ]
    assert names
    for name in names:
        assert re.fullmatch(r"[A-Z][A-Z0-9_]{0,15}", name), name  # 16 characters at most


def test_the_mavproxy_script_is_valid_shell() -> None:
    subprocess.run(["sh", "-n", str(KIT / "mavproxy.sh")], check=True)


def test_the_wiring_drawing_is_drawn_by_its_script(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location(
        "draw_wiring", KIT.parent / "tools" / "draw_wiring.py"
    )
    assert spec is not None and spec.loader is not None
    draw_wiring = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(draw_wiring)
    png = draw_wiring.draw(tmp_path / "wiring.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (KIT / "wiring.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
