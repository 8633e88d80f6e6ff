"""The parameter table: names, types, keys; set, refuse, keep; persistence; notification."""

import math
import re
from decimal import Decimal

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from payload_ctrl.config import (
    Config,
    config_items,
    config_value,
    default_config,
    load_config,
    setting_rule,
)
from payload_ctrl.config.params import (
    ParamTable,
    param_defs,
    shortest_float32_decimal,
)
from payload_ctrl.mavlink.ids import (
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    MAV_PARAM_TYPE_UINT8,
)
from tests.config.strategies import RELAXED


def f32(x: float) -> float:
    """The float32 nearest ``x``, by numpy (independent of the code under test)."""
    return float(np.float32(x))


DEFS = param_defs()


@pytest.fixture
def saved(tmp_path):
    """A table over the defaults saved to a file, with a record of change notifications."""
    path = tmp_path / "payload-ctrl.toml"
    path.write_text("")
    changes: list[tuple[Config, Config]] = []
    table = ParamTable(
        default_config(), path, on_change=lambda old, new: changes.append((old, new))
    )
    return table, path, changes


def test_names_are_unique_upper_case_and_fit_param_id():
    names = [d.name for d in DEFS]
    assert len(set(names)) == len(names)
    for name in names:
        assert len(name) <= 16, name
        assert re.fullmatch(r"[A-Z][A-Z0-9_]*", name), name


def test_table_order_is_fixed_and_is_names():
    table = ParamTable(default_config())
    assert list(table.names()) == [d.name for d in DEFS]
    assert [table.index(n) for n in table.names()] == list(range(len(DEFS)))


def test_every_param_maps_to_a_real_setting_of_its_type():
    cfg = default_config()
    keys = [d.key for d in DEFS]
    assert len(set(keys)) == len(keys)
    for d in DEFS:
        value = config_value(cfg, d.key)
        hint, rule = setting_rule(d.key)
        assert rule is not None
        if d.param_type == MAV_PARAM_TYPE_REAL32:
            assert hint is float and isinstance(value, float), d
        else:
            assert d.param_type in (MAV_PARAM_TYPE_UINT8, MAV_PARAM_TYPE_INT32)
            assert hint is int and isinstance(value, int), d
        assert d.min_value <= value <= d.max_value, d
        if rule.lo is not None:
            assert d.min_value == rule.lo
        if rule.hi is not None:
            assert d.max_value == rule.hi


def test_params_cover_geometry_limits_calibration_region_mount_rates_identity():
    keys = {d.key for d in DEFS}
    for n in (1, 2, 3):
        for leaf in ("a_m", "min_deg", "max_deg", "max_rpm", "servo_id", "zero_tick", "sign"):
            assert f"arm.j{n}.{leaf}" in keys
    assert {f"arm.park_deg[{i}]" for i in range(3)} <= keys
    assert {f"region.allowed[0].{c}[{i}]" for c in ("lo", "hi") for i in range(3)} <= keys
    assert {f"mount.offset_m[{i}]" for i in range(3)} | {
        f"mount.rpy_deg[{i}]" for i in range(3)
    } <= keys
    assert {
        "mavlink.sysid",
        "mavlink.compid",
        "mavlink.status_hz",
        "control.attitude_stale_s",
    } <= keys


def test_numeric_settings_left_out_are_the_ones_that_do_nothing_or_are_not_first_box():
    """Every number in the configuration is a parameter, except j2/j3 d (must be 0) and boxes
    after the first allowed one; strings, booleans and signing stay file-only."""
    mapped = {d.key for d in DEFS}
    for key, value in config_items(default_config()).items():
        if isinstance(value, bool) or not isinstance(value, int | float | tuple) or value == ():
            continue
        keys = [f"{key}[{i}]" for i in range(3)] if isinstance(value, tuple) else [key]
        for k in keys:
            if k in ("arm.j2.d_m", "arm.j3.d_m"):
                assert k not in mapped
            else:
                assert k in mapped, k


def test_get_and_type_of_known_and_unknown_names():
    table = ParamTable(default_config())
    assert table.get("ARM_J2_MAX_DEG") == 100.0
    assert table.get("REG_Z_MAX") == 0.32
    assert table.get("MAV_COMPID") == 50.0
    assert table.param_type("ARM_J1_SIGN") == MAV_PARAM_TYPE_INT32
    assert table.param_type("MAV_COMPID") == MAV_PARAM_TYPE_UINT8
    assert table.param_type("REG_X_MIN") == MAV_PARAM_TYPE_REAL32
    for call in (table.get, table.param_type, table.index):
        with pytest.raises(KeyError):
            call("NOT_A_PARAM")
    with pytest.raises(KeyError):
        table.set("NOT_A_PARAM", 1.0)


def test_accepted_set_changes_the_config_the_file_and_notifies(saved):
    table, path, changes = saved
    old = table.config
    assert table.set("ARM_J2_MAX_DEG", 95.0) == (True, 95.0, "")
    assert table.get("ARM_J2_MAX_DEG") == 95.0
    assert table.config.arm.j2.max_deg == 95.0
    assert changes == [(old, table.config)]
    assert load_config(path) == table.config


def test_restart_reloads_what_was_set(saved):
    table, path, _ = saved
    table.set("REG_X_MAX", 0.2)
    table.set("MAV_COMPID", 42)
    table.set("ARM_J3_SIGN", -1)
    restarted = ParamTable(load_config(path), path)
    assert restarted.get("REG_X_MAX") == 0.2
    assert restarted.get("MAV_COMPID") == 42
    assert restarted.get("ARM_J3_SIGN") == -1
    assert restarted.config == table.config


@pytest.mark.parametrize(
    ("name", "value", "reason"),
    [
        ("REG_X_MIN", 0.2, "region.allowed[0].lo[0]: x 0.2 m is not below hi 0.155 m"),
        ("REG_Z_MAX", 0.15, "region: leaves out the parking pose"),
        ("ARM_J2_MIN_DEG", 100.0, "arm.j2.min_deg: 100.0 is not below max_deg 100.0"),
        ("ARM_J2_MAX_DEG", 80.0, "arm.park_deg[1]: 90.0 deg is outside joint 2's travel"),
        ("ARM_J2_ZERO_TICK", 1023.0, "arm.j2: travel 0.0..100.0 deg is outside the servo range"),
        ("ARM_J3_ZERO_TICK", 100.0, "arm.park_deg[2]: -90.0 deg is outside joint 3's travel"),
        ("ARM_J3_SERVO_ID", 2.0, "arm.j3.servo_id: 2 is also joint 2's id"),
        ("ARM_J1_MAX_RPM", 60.0, "arm.j1.max_rpm: 60.0 is above the maximum 59"),
        ("BRD_RECON_MIN_S", 10.0, "board.reconnect_min_s: 10.0 is above reconnect_max_s 5.0"),
        ("ARM_J1_SIGN", 0.0, "arm.j1.sign: 0 is not one of -1, 1"),
        ("MAV_COMPID", 3.0, "mavlink.compid: 3 is below the minimum 7"),
        ("MAV_COMPID", 3.5, "MAV_COMPID: 3.5 is not an integer"),
        ("MAV_SYSID", 256.0, "MAV_SYSID: 256 does not fit the parameter type (0..255)"),
        ("ATT_STALE_S", math.nan, "ATT_STALE_S: nan is not a finite number"),
        ("HOLD_RATE_HZ", math.inf, "HOLD_RATE_HZ: inf is not a finite number"),
        ("REG_X_MAX", 1e39, "REG_X_MAX: 1e+39 does not fit a float32"),
        ("HB_RATE_HZ", 1e-45, "mavlink.heartbeat_hz: 1e-45 is below the minimum 0.5"),
        ("STAT_RATE_HZ", 1e-45, "mavlink.status_hz: 1e-45 is below the minimum 0.2"),
        ("BRD_TIMEOUT_S", 1e-45, "board.status_timeout_s: 1e-45 is below the minimum 0.2"),
        ("MOVE_TOL_DEG", 1e-45, "control.move_tolerance_deg: 1e-45 is below the minimum 0.5"),
        ("LOG_FLUSH_S", 3.4e38, "log.flush_interval_s: 3.4e+38 is above the maximum 1"),
        ("TILT_MAX_DEG", 89.0, "control.tilt_limit_deg: 89.0 is above the maximum 60"),
        ("BRD_BAUD", 1200.0, "board.baud: 1200 is not one of 57600, 115200"),
    ],
)
def test_refused_set_keeps_the_value_config_and_file(saved, name, value, reason):
    table, path, changes = saved
    before, kept, text = table.config, table.get(name), path.read_text()
    accepted, in_force, why = table.set(name, value)
    assert not accepted
    assert in_force == kept == table.get(name)
    assert why.startswith(reason), why
    assert table.config is before
    assert path.read_text() == text
    assert changes == []


def test_whole_config_check_sees_earlier_changes(saved):
    """A value allowed on its own is refused when it clashes with one set before."""
    table, _, _ = saved
    assert ParamTable(default_config()).set("BRD_RECON_MIN_S", 2.0)[0]
    assert ParamTable(default_config()).set("ARM_J3_SERVO_ID", 9)[0]
    assert table.set("BRD_RECON_MAX_S", 1.0)[0]
    assert table.set("BRD_RECON_MIN_S", 2.0) == (
        False,
        0.5,
        "board.reconnect_min_s: 2.0 is above reconnect_max_s 1.0",
    )
    assert table.set("ARM_J2_SERVO_ID", 9)[0]
    assert table.set("ARM_J3_SERVO_ID", 9) == (
        False,
        3.0,
        "arm.j3.servo_id: 9 is also joint 2's id",
    )


def test_a_float32_from_the_wire_is_kept_as_its_shortest_decimal(saved):
    table, path, _ = saved
    wire = f32(0.15)
    assert wire != 0.15
    accepted, in_force, _ = table.set("REG_X_MAX", wire)
    assert accepted and in_force == 0.15
    assert "hi = [0.15, 0.155, 0.32]" in path.read_text()


def test_writing_back_the_float32_of_the_value_changes_nothing(saved):
    table, path, changes = saved
    exact = table.get("PHI_TIE_DEG")
    mtime = path.stat().st_mtime_ns
    assert table.set("PHI_TIE_DEG", f32(exact)) == (True, exact, "")
    assert table.get("PHI_TIE_DEG") == exact
    assert changes == []
    assert path.stat().st_mtime_ns == mtime


def test_integer_params_take_whole_floats(saved):
    table, _, _ = saved
    assert table.set("ARM_J1_SERVO_ID", 7.0) == (True, 7.0, "")
    assert table.config.arm.j1.servo_id == 7 and isinstance(table.config.arm.j1.servo_id, int)


def test_without_a_file_changes_stay_in_memory():
    table = ParamTable(default_config())
    assert table.path is None
    assert table.set("STAT_RATE_HZ", 5.0) == (True, 5.0, "")
    assert table.config.mavlink.status_hz == 5.0


def test_a_set_that_cannot_be_saved_is_refused_and_kept(tmp_path):
    table = ParamTable(default_config(), tmp_path / "absent" / "payload-ctrl.toml")
    accepted, in_force, why = table.set("STAT_RATE_HZ", 5.0)
    assert (accepted, in_force) == (False, 10.0)
    assert why == "not saved: No such file or directory"
    assert table.config == default_config()


@given(st.floats(allow_nan=False, allow_infinity=False, width=32))
def test_shortest_decimal_has_the_same_float32(x):
    y = shortest_float32_decimal(x)
    assert f32(y) == f32(x)
    digits = len(Decimal(repr(y)).normalize().as_tuple().digits)
    assert digits <= 9
    if digits > 1:  # one digit fewer no longer names the same float32
        assert f32(float(f"{f32(x):.{digits - 1}g}")) != f32(x)


@RELAXED
@given(st.sampled_from([d.name for d in DEFS]), st.floats(-2000.0, 2000.0) | st.integers(-300, 300))
def test_any_set_is_either_in_force_or_changes_nothing(name, value):
    table = ParamTable(default_config())
    before = table.config
    accepted, in_force, why = table.set(name, float(value))
    assert in_force == table.get(name)
    if not accepted:
        assert why and table.config is before
        return
    assert why == ""
    assert f32(in_force) == f32(float(value))
    # Only the parameter's own setting moved (a vector item shows as its whole vector).
    root = re.sub(r"\[\d\]$", "", table.definition(name).key)
    old, new = config_items(before), config_items(table.config)
    assert {k for k in old if old[k] != new[k]} <= {root}
