"""The configuration's defaults give the core the defaults it documents."""

import contextlib
import inspect
import math
from dataclasses import fields, is_dataclass
from pathlib import Path

import pytest

from payload_ctrl.app.recording import Recorder
from payload_ctrl.app.wiring import (
    COMMAND_FRAME_BYTES,
    board_link,
    component_config,
    controller_settings,
    signing_config,
)
from payload_ctrl.board.link import BoardLink
from payload_ctrl.config import (
    BoxConfig,
    Config,
    config_items,
    config_with,
    default_config,
    load_config,
    load_config_text,
    setting_rule,
)
from payload_ctrl.core.settings import ControllerSettings
from payload_ctrl.errors import ConfigError
from payload_ctrl.estimation.attitude import AttitudeFilterConfig
from payload_ctrl.mavlink.component_config import ComponentConfig
from payload_ctrl.mavlink.signing import SigningConfig
from payload_ctrl.tools.run import endpoints_of

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "config.example.toml"


def test_default_config_gives_the_core_its_own_defaults():
    got = controller_settings(default_config())
    ref = ControllerSettings()
    assert got.arm == ref.arm
    assert got.region == ref.region
    assert got.attitude_stale_s == ref.attitude_stale_s
    assert got.tilt_limit_rad == pytest.approx(ref.tilt_limit_rad)
    assert got.hold_rate_hz == ref.hold_rate_hz
    assert got.board_timeout_s == ref.board_timeout_s
    assert got.baud == ref.baud


def test_filter_tuning_in_degrees_is_the_filters_own_to_half_a_percent():
    got = controller_settings(default_config()).attitude_filter
    ref = AttitudeFilterConfig()
    for name in ("roll_pitch_accel_std_rad_s2", "roll_pitch_std_rad", "rate_std_rad_s"):
        assert getattr(got, name) == pytest.approx(getattr(ref, name), rel=5e-3)
    assert got.gate_probability == pytest.approx(ref.gate_probability, abs=2e-6)


def test_an_arm_command_frame_is_19_bytes():
    # 'b', size, id, 15 payload bytes, checksum (docs/board-protocol.md)
    assert COMMAND_FRAME_BYTES == 19


def test_a_file_value_reaches_the_core():
    cfg = load_config_text("[control]\ntilt_limit_deg = 20.0\n")
    assert controller_settings(cfg).tilt_limit_rad == pytest.approx(math.radians(20))


# ---------------------------------------------------------------- every key wired in one place

START_ONLY = {
    "mavlink.url": "tools/run.py endpoints_of: the MAVLink link (--mavlink)",
    "board.url": "tools/run.py endpoints_of: the board's port (--board)",
    "log.tlog_path": "tools/run.py endpoints_of: the recording (--log)",
    "log.verbosity": "tools/run.py setup_logging: the log level (--verbose)",
    "log.json_lines": "tools/run.py setup_logging: the log format (--json-log)",
    "log.flush_interval_s": "app/process.py _open_recorder: the recording's flush interval",
}
"""Settings read where they are used at start, not through a builder of app/wiring.py."""
ONE_VALUE = {"arm.j2.d_m", "arm.j3.d_m"}
"""Settings the whole-config rules hold at one value (0: the shoulder-elbow chain is planar)."""

OTHER_STRINGS = {
    "mavlink.url": "udpin:0.0.0.0:14551",
    "board.url": "/dev/ttyUSB1",
    "log.tlog_path": "other.tlog",
}
UNIX_TIME_S = 1_700_000_000.0
KEY = bytes(range(32))


def key_file(path: Path, key: bytes = KEY) -> Path:
    path.write_bytes(key)
    path.chmod(0o600)
    return path


def built(config: Config) -> dict[str, object]:
    """What the wiring builds of ``config``, comparable between two configurations."""
    link = board_link(config, "loop://")
    signing = signing_config(config, UNIX_TIME_S)
    return {
        "controller": controller_settings(config),
        "component": component_config(config),
        "board link": (
            link.url,
            link.baud,
            link.status_timeout_s,
            link.reopen_after_s,
            link.backoff_s,
            link.backoff_max_s,
        ),
        "signing": None
        if signing is None
        else (signing.key, signing.required, signing.initial_timestamp, signing.link_id),
    }


def other_values(config: Config, key: str, value: object, spare_key: Path) -> list[object]:
    """Values other than ``value`` to try at ``key`` (the first the configuration takes wins)."""
    _, rule = setting_rule(key)
    if key == "mavlink.signing_key_file":
        return [str(spare_key)]
    if key in OTHER_STRINGS:
        return [OTHER_STRINGS[key]]
    if rule is not None and rule.choices:
        return [c for c in rule.choices if c != value]
    if isinstance(value, bool):
        return [not value]
    if isinstance(value, str):
        return [value + "x"]
    if isinstance(value, int):
        return [value + 1, value - 1, value + 10]
    if value == ():  # an empty list of boxes: one far from the arm
        return [(BoxConfig("far", (1.5, 1.5, 1.5), (1.9, 1.9, 1.9)),)]
    assert isinstance(value, float), key
    lo = rule.lo if rule is not None and rule.lo is not None else value - 1.0
    hi = rule.hi if rule is not None and rule.hi is not None else value + 1.0
    return [value + 0.01, value - 0.01, (value + hi) / 2, (value + lo) / 2, value * 1.01]


def settings_and_items(config: Config) -> list[tuple[str, object]]:
    """Every setting of ``config`` by key, vectors item by item."""
    out: list[tuple[str, object]] = []
    for key, value in config_items(config).items():
        if isinstance(value, tuple) and value and not isinstance(value[0], BoxConfig):
            out += [(f"{key}[{i}]", item) for i, item in enumerate(value)]
        else:
            out.append((key, value))
    return out


def test_every_setting_reaches_a_built_setting_or_is_read_at_start(tmp_path: Path):
    base = config_with(
        default_config(), "mavlink.signing_key_file", str(key_file(tmp_path / "a.key"))
    )
    spare = key_file(tmp_path / "b.key", bytes(reversed(KEY)))
    before = built(base)
    unwired, wired_start_only, unchangeable = [], [], []
    for key, value in settings_and_items(base):
        for other in other_values(base, key, value, spare):
            if other == value:
                continue
            with contextlib.suppress(ConfigError):
                changed = config_with(base, key, other)
                break
        else:
            unchangeable.append(key)
            continue
        after = built(changed)
        start_only = key.split("[", 1)[0] in START_ONLY
        if after == before and not start_only:
            unwired.append(key)
        if after != before and start_only:
            wired_start_only.append(key)
    assert set(unchangeable) == ONE_VALUE, f"no other value taken: {unchangeable}"
    assert not unwired, f"set by no builder of app/wiring.py nor read at start: {unwired}"
    assert not wired_start_only, f"built after all; not start-only: {wired_start_only}"
    assert set(START_ONLY) <= set(config_items(base))


def test_the_links_settings_read_at_start_reach_the_endpoints():
    base = default_config()
    for key in ("mavlink.url", "board.url", "log.tlog_path"):
        changed = config_with(base, key, OTHER_STRINGS[key])
        assert endpoints_of(changed, None, None, None) != endpoints_of(base, None, None, None)


# ---------------------------------------------------------------- one default per setting


def differences(built: object, library: object, where: str) -> list[str]:
    """``where.field: library L, shipped S`` for each field that differs (floats to 1e-9)."""
    if is_dataclass(built):
        out = []
        for f in fields(built):
            out += differences(
                getattr(built, f.name), getattr(library, f.name), f"{where}.{f.name}"
            )
        return out
    if isinstance(built, tuple) and isinstance(library, tuple) and len(built) == len(library):
        return [d for i, b in enumerate(built) for d in differences(b, library[i], f"{where}[{i}]")]
    if isinstance(built, float) and isinstance(library, float):
        same = math.isclose(built, library, rel_tol=1e-9, abs_tol=1e-12)
    else:
        same = built == library
    return [] if same else [f"{where}: library {library!r}, shipped {built!r}"]


def default_of(cls: type, parameter: str) -> object:
    return inspect.signature(cls).parameters[parameter].default


SHIPPED = {
    "default_config()": default_config,
    "docs/config.example.toml": lambda: load_config(EXAMPLE),
}


@pytest.mark.xfail(strict=True, reason="library defaults still differ")
@pytest.mark.parametrize("source", list(SHIPPED))
def test_the_shipped_configuration_builds_the_library_defaults(source: str, tmp_path: Path):
    shipped = SHIPPED[source]()
    with_key = config_with(shipped, "mavlink.signing_key_file", str(key_file(tmp_path / "k.key")))
    signing = signing_config(with_key, UNIX_TIME_S)
    assert signing is not None
    link = board_link(shipped, "loop://")
    found = [
        *differences(controller_settings(shipped), ControllerSettings(), "ControllerSettings"),
        *differences(component_config(shipped), ComponentConfig(), "ComponentConfig"),
        *(
            f"BoardLink.{name}: library {default_of(BoardLink, name)!r},"
            f" shipped {getattr(link, name)!r}"
            for name in ("baud", "status_timeout_s", "reopen_after_s", "backoff_s", "backoff_max_s")
            if getattr(link, name) != default_of(BoardLink, name)
        ),
        *differences(
            (signing.required, signing.link_id),
            (default_of(SigningConfig, "required"), default_of(SigningConfig, "link_id")),
            "SigningConfig(required, link_id)",
        ),
        *differences(
            shipped.log.flush_interval_s,
            default_of(Recorder, "flush_interval_s"),
            "Recorder.flush_interval_s",
        ),
    ]
    assert not found, "\n".join(found)
