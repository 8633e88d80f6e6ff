"""The configuration's defaults give the core the defaults it documents."""

import contextlib
import inspect
import math
from dataclasses import MISSING, Field, fields, is_dataclass
from pathlib import Path
from typing import NamedTuple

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
from payload_ctrl.errors import ConfigError
from payload_ctrl.estimation.attitude import AttitudeFilterConfig
from payload_ctrl.estimation.target_track import TargetTrackConfig
from payload_ctrl.kinematics import default_arm, default_region
from payload_ctrl.tools.run import endpoints_of

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "config.example.toml"


def test_default_config_gives_the_core_its_documented_settings():
    got = controller_settings(default_config())
    assert got.arm == default_arm()
    assert got.region == default_region()
    assert got.attitude_stale_s == 0.5
    assert got.tilt_limit_rad == pytest.approx(math.radians(30.0))
    assert got.hold_rate_hz == 20.0
    assert got.board_timeout_s == 0.5
    assert got.baud == 115200


def test_filter_tuning_in_degrees_gives_the_documented_si_tuning_exactly():
    # docs/attitude-filter.md: 4 rad/s^2, 0.015 rad, 0.08 rad/s, gate 0.9999
    got = controller_settings(default_config()).attitude_filter
    assert got.roll_pitch_accel_std_rad_s2 == 4.0
    assert got.roll_pitch_std_rad == 0.015
    assert got.rate_std_rad_s == 0.08
    assert got.gate_probability == 0.9999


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


def each_setting_changed(tmp_path: Path) -> tuple[Config, list[tuple[str, Config | None]]]:
    """A configuration with a signing key, and for each setting of it (by key) the same with
    that setting changed (None: it takes no other value)."""
    base = config_with(
        default_config(), "mavlink.signing_key_file", str(key_file(tmp_path / "a.key"))
    )
    spare = key_file(tmp_path / "b.key", bytes(reversed(KEY)))
    out: list[tuple[str, Config | None]] = []
    for key, value in settings_and_items(base):
        changed = None
        for other in other_values(base, key, value, spare):
            if other == value:
                continue
            with contextlib.suppress(ConfigError):
                changed = config_with(base, key, other)
                break
        out.append((key, changed))
    return base, out


def test_every_setting_reaches_a_built_setting_or_is_read_at_start(tmp_path: Path):
    base, each_changed = each_setting_changed(tmp_path)
    before = built(base)
    unwired, wired_start_only, unchangeable = [], [], []
    for key, changed in each_changed:
        if changed is None:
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


NO_DEFAULT = inspect.Parameter.empty
"""What a library setting without a default of its own has as its default here."""
NESTED_SETTINGS = (AttitudeFilterConfig, TargetTrackConfig)
"""Settings classes inside the controller core's settings, looked into field by field."""
BOARD_LINK_SETTINGS = ("baud", "status_timeout_s", "reopen_after_s", "backoff_s", "backoff_max_s")
SIGNING_SETTINGS = ("required", "link_id")
"""The signing settings compared (the rest are the key and what its files and the clock hold)."""


def default_of(cls: type, parameter: str) -> object:
    return inspect.signature(cls).parameters[parameter].default


def field_default(f: Field[object]) -> object:
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:
        return f.default_factory()
    return NO_DEFAULT


class Setting(NamedTuple):
    """A library setting as built, and its library default (NO_DEFAULT: none)."""

    value: object
    library_default: object


def library_settings(obj: object, where: str, names: tuple[str, ...] = ()) -> dict[str, Setting]:
    """``where.field`` -> (value in ``obj``, the library's default) of each field of ``obj``
    (of ``names`` only, when given); nested settings classes field by field."""
    out: dict[str, Setting] = {}
    for f in fields(obj):  # type: ignore[arg-type]
        if names and f.name not in names:
            continue
        value = getattr(obj, f.name)
        if isinstance(value, NESTED_SETTINGS):
            out |= library_settings(value, f"{where}.{f.name}")
        else:
            out[f"{where}.{f.name}"] = Setting(value, field_default(f))
    return out


def built_settings(config: Config) -> dict[str, Setting]:
    """Every library setting ``run`` builds of ``config`` (a signing key named), with the
    library's default for it."""
    link = board_link(config, "loop://")
    signing = signing_config(config, UNIX_TIME_S)
    assert signing is not None
    return {
        **library_settings(controller_settings(config), "ControllerSettings"),
        **library_settings(component_config(config), "ComponentConfig"),
        **{
            f"BoardLink.{name}": Setting(getattr(link, name), default_of(BoardLink, name))
            for name in BOARD_LINK_SETTINGS
        },
        **library_settings(signing, "SigningConfig", SIGNING_SETTINGS),
        "Recorder.flush_interval_s": Setting(
            config.log.flush_interval_s, default_of(Recorder, "flush_interval_s")
        ),
    }


SHIPPED = {
    "default_config()": default_config,
    "docs/config.example.toml": lambda: load_config(EXAMPLE),
}


@pytest.mark.parametrize("source", list(SHIPPED))
def test_the_shipped_configuration_builds_the_library_defaults(source: str, tmp_path: Path):
    shipped = SHIPPED[source]()
    with_key = config_with(shipped, "mavlink.signing_key_file", str(key_file(tmp_path / "k.key")))
    found = [
        difference
        for where, (value, default) in built_settings(with_key).items()
        if default is not NO_DEFAULT
        for difference in differences(value, default, where)
    ]
    assert not found, "\n".join(found)


def test_what_a_key_sets_has_no_library_default(tmp_path: Path):
    base, each_changed = each_setting_changed(tmp_path)
    before = built_settings(base)
    with_default = sorted(
        f"{key} sets {where}, which has a library default"
        for key, changed in each_changed
        if changed is not None
        for where, setting in built_settings(changed).items()
        if setting.value != before[where].value and setting.library_default is not NO_DEFAULT
    )
    assert not with_default, "\n".join(with_default)
