"""Every way a configuration is refused: the key and the reason, and nothing else changes."""

import math
from dataclasses import replace

import pytest
from hypothesis import given
from hypothesis import strategies as st

from payload_ctrl.config import (
    BoxConfig,
    Config,
    config_from_mapping,
    config_with,
    default_config,
    load_config,
    load_config_text,
)
from payload_ctrl.errors import ConfigError, PayloadCtrlError


def refusal(text: str) -> str:
    with pytest.raises(ConfigError) as info:
        load_config_text(text)
    return str(info.value)


@pytest.mark.parametrize(
    ("text", "key", "reason"),
    [
        # unknown keys
        ("colour = 1", "colour", "unknown key"),
        ("[arm.j4]\na_m = 0.1", "arm.j4", "unknown key"),
        ("[arm.j1]\nlength = 0.1", "arm.j1.length", "unknown key"),
        ("[[region.allowed]]\nlo=[0,0,0]\nhi=[1,1,1]\nsize=2", "region.allowed[0].size", "unknown"),
        # wrong types
        ('[arm.j1]\na_m = "0.02"', "arm.j1.a_m", "expected a number, got a string"),
        ("[arm.j1]\na_m = true", "arm.j1.a_m", "expected a number, got a boolean"),
        ("[arm.j1]\nservo_id = 1.0", "arm.j1.servo_id", "expected an integer, got a float"),
        ("[arm.j1]\nservo_id = true", "arm.j1.servo_id", "expected an integer, got a boolean"),
        ("[mavlink]\nsigning_required = 1", "mavlink.signing_required", "expected a boolean"),
        ("[mavlink]\nurl = 14550", "mavlink.url", "expected a string, got an integer"),
        ("arm = 3", "arm", "expected a table, got an integer"),
        ("[arm]\nj1 = [1, 2]", "arm.j1", "expected a table, got an array"),
        ("[arm]\npark_deg = [0, 90]", "arm.park_deg", "expected an array of 3 numbers, got 2"),
        ("[arm]\npark_deg = 0", "arm.park_deg", "expected an array of 3 numbers"),
        ('[arm]\npark_deg = [0, "90", 0]', "arm.park_deg[1]", "expected a number"),
        ("[region]\nallowed = 1", "region.allowed", "expected an array of tables"),
        ("[region]\nallowed = [1]", "region.allowed[0]", "expected a table"),
        ("[[region.allowed]]\nlo = [0, 0, 0]", "region.allowed[0].hi", "missing"),
        ('[log]\ntlog_path = "a\\nb"', "log.tlog_path", "control character"),
        ("[log]\ntlog_path = 1979-05-27", "log.tlog_path", "expected a string"),
        # not finite
        ("[arm.j1]\na_m = nan", "arm.j1.a_m", "not a finite number"),
        ("[arm.j1]\nmax_deg = inf", "arm.j1.max_deg", "not a finite number"),
        ("[mount]\noffset_m = [0, -inf, 0]", "mount.offset_m[1]", "not a finite number"),
        ("[control]\nhold_rate_hz = 100000000000000000000000", "control.hold_rate_hz", "maximum"),
        # out of range: closed and open bounds, choices
        ("[arm.j2]\nmax_deg = 180.5", "arm.j2.max_deg", "above the maximum 180"),
        ("[arm.j1]\na_m = 0", "arm.j1.a_m", "below the minimum 0.001"),
        ("[arm.j1]\nmax_rpm = 60", "arm.j1.max_rpm", "above the maximum 59"),
        ("[arm.j1]\nservo_id = 254", "arm.j1.servo_id", "above the maximum 253"),
        ("[arm.j1]\nzero_tick = -1", "arm.j1.zero_tick", "below the minimum 0"),
        ("[arm.j1]\nsign = 0", "arm.j1.sign", "not one of -1, 1"),
        ("[mavlink]\ncompid = 1", "mavlink.compid", "below the minimum 7"),
        ("[mavlink]\nsysid = 256", "mavlink.sysid", "above the maximum 255"),
        ("[control]\ntilt_limit_deg = 89", "control.tilt_limit_deg", "above the maximum 60"),
        # tiny values that would leave a vehicle without heartbeat, status or board
        ("[mavlink]\nheartbeat_hz = 1e-45", "mavlink.heartbeat_hz", "below the minimum 0.5"),
        ("[mavlink]\nstatus_hz = 1e-45", "mavlink.status_hz", "below the minimum 0.2"),
        ("[board]\nstatus_timeout_s = 1e-45", "board.status_timeout_s", "below the minimum 0.2"),
        ("[board]\nbaud = 1200", "board.baud", "not one of 57600, 115200"),
        ("[control]\nmove_tolerance_deg = 1e-45", "control.move_tolerance_deg", "minimum 0.5"),
        ("[log]\nflush_interval_s = 1.5", "log.flush_interval_s", "above the maximum 1"),
        ('[log]\nverbosity = "loud"', "log.verbosity", "not one of"),
        (
            "[[region.allowed]]\nlo = [0, 0, 0]\nhi = [3, 1, 1]",
            "region.allowed[0].hi[0]",
            "maximum",
        ),
        # whole-config rules
        ("[arm.j2]\nmin_deg = 100", "arm.j2.min_deg", "not below max_deg 100.0"),
        ("[arm.j3]\nd_m = 0.01", "arm.j3.d_m", "not 0"),
        ("[arm.j3]\nservo_id = 1", "arm.j3.servo_id", "also joint 1's id"),
        ("[arm.j2]\nzero_tick = 1023", "arm.j2", "outside the servo range"),
        ("[arm]\npark_deg = [160, 90, -90]", "arm.park_deg[0]", "outside joint 1's travel"),
        ("[arm]\npark_deg = [0, 110, -90]", "arm.park_deg[1]", "outside joint 2's travel"),
        ("[region]\nallowed = []", "region.allowed", "needs at least one box"),
        (
            "[[region.allowed]]\nlo = [0.2, -1, 0]\nhi = [0.1, 1, 1]",
            "region.allowed[0].lo[0]",
            "x 0.2 m is not below hi 0.1 m",
        ),
        (
            "[[region.allowed]]\nlo = [-0.3, -0.3, 0]\nhi = [0.3, 0.3, 0.1]",
            "region",
            "leaves out the parking pose",
        ),
        (
            '[[region.keep_out]]\nname = "camera"\nlo = [0.1, -0.05, 0.15]\nhi = [0.2, 0.05, 0.25]',
            "region",
            "keep-out box 'camera'",
        ),
        ("[mavlink]\nsigning_required = true", "mavlink.signing_required", "signing_key_file"),
        ("[board]\nreconnect_min_s = 9", "board.reconnect_min_s", "above reconnect_max_s 5.0"),
    ],
)
def test_refused_with_key_and_reason(text, key, reason):
    message = refusal(text)
    assert message.startswith(f"{key}: "), message
    assert reason in message


def test_not_toml_is_refused_with_the_source_name():
    message = refusal("[arm\n")
    assert message.startswith("<text>: not valid TOML")


def test_missing_file_is_refused_with_its_path(tmp_path):
    path = tmp_path / "absent.toml"
    with pytest.raises(ConfigError, match=f"^{path}: cannot read"):
        load_config(path)


def test_non_utf8_file_is_refused(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(b'[log]\ntlog_path = "caf\xe9"\n')
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_config(path)


def test_config_error_is_the_projects_value_error():
    with pytest.raises(PayloadCtrlError):
        load_config_text("[arm.j1]\na_m = -1")
    with pytest.raises(ValueError):
        load_config_text("[arm.j1]\na_m = -1")


def test_configs_made_in_code_are_checked_too():
    cfg = default_config()
    with pytest.raises(ConfigError, match=r"^mavlink\.status_hz: "):
        replace(cfg, mavlink=replace(cfg.mavlink, status_hz=math.nan))
    with pytest.raises(ConfigError, match=r"^region.keep_out\[0\].name: expected a string"):
        replace(cfg, region=replace(cfg.region, keep_out=(BoxConfig(3, (0, 0, 0), (1, 1, 1)),)))  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"^arm: expected ArmConfig, got "):
        Config(arm=None)  # type: ignore[arg-type]


def test_config_with_refuses_and_leaves_the_original():
    cfg = default_config()
    with pytest.raises(ConfigError, match=r"^arm\.j2\.max_deg: "):
        config_with(cfg, "arm.j2.max_deg", -200.0)
    with pytest.raises(ConfigError, match=r"^arm\.j9\.max_deg: no such key"):
        config_with(cfg, "arm.j9.max_deg", 1.0)
    with pytest.raises(ConfigError, match=r"no such key"):
        config_with(cfg, "arm.park_deg[3]", 1.0)
    assert cfg == default_config()


_KEYS = st.sampled_from(
    [
        "arm",
        "j1",
        "j2",
        "a_m",
        "max_deg",
        "region",
        "allowed",
        "lo",
        "hi",
        "name",
        "mavlink",
        "compid",
        "url",
        "log",
        "verbosity",
        "park_deg",
        "mount",
        "rpy_deg",
        "colour",
    ]
)
_LEAVES = (
    st.none()
    | st.booleans()
    | st.integers(-(2**70), 2**70)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=5)
)
_TREES = st.recursive(
    _LEAVES,
    lambda children: st.lists(children, max_size=4) | st.dictionaries(_KEYS, children, max_size=4),
    max_leaves=12,
)


@given(st.dictionaries(_KEYS, _TREES, max_size=4))
def test_any_parsed_table_gives_a_config_or_a_config_error(table):
    try:
        cfg = config_from_mapping(table)
    except ConfigError as err:
        key, sep, reason = str(err).partition(": ")
        assert sep and key and reason
    else:
        assert isinstance(cfg, Config)
