"""Hypothesis strategies for valid configurations, drawn from the settings' own rules."""

from dataclasses import fields

from hypothesis import HealthCheck, assume, settings
from hypothesis import strategies as st

from payload_ctrl.config import (
    ArmConfig,
    BoardConfig,
    BoxConfig,
    Config,
    ControlConfig,
    FilterConfig,
    JointConfig,
    LogConfig,
    MavlinkConfig,
    MountConfig,
    RegionConfig,
    Rule,
    setting_rule,
)
from payload_ctrl.errors import ConfigError

RELAXED = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])
"""The machine is shared: no per-example deadline, and slow generation is not a failure."""

TEXT = st.text(
    st.characters(codec="utf-8", min_codepoint=0x20, exclude_characters="\x7f"),
    max_size=12,
)


def number(rule: Rule) -> st.SearchStrategy[float]:
    assert rule.lo is not None and rule.hi is not None
    return st.floats(
        rule.lo, rule.hi, exclude_min=rule.lo_open, exclude_max=rule.hi_open, allow_nan=False
    )


def setting(section: str, name: str) -> st.SearchStrategy[object]:
    """Any value the rule of ``section.name`` accepts on its own."""
    hint, rule = setting_rule(f"{section}.{name}")
    assert rule is not None
    if rule.choices:
        return st.sampled_from(rule.choices)
    if hint is bool:
        return st.booleans()
    if hint is str:
        return TEXT
    if hint is int:
        assert rule.lo is not None and rule.hi is not None
        return st.integers(int(rule.lo), int(rule.hi))
    if hint is float:
        return number(rule)
    return st.tuples(number(rule), number(rule), number(rule))  # a 3-vector


def section(cls: type, name: str) -> st.SearchStrategy[object]:
    return st.builds(cls, **{f.name: setting(name, f.name) for f in fields(cls)})


@st.composite
def joint(draw: st.DrawFn, number_: int, park_deg: float) -> JointConfig:
    """A joint whose travel (inside the servo range) holds ``park_deg`` (|park_deg| <= 100)."""
    return JointConfig(
        a_m=draw(st.floats(0.01, 0.4)),
        d_m=draw(st.floats(-0.5, 0.5)) if number_ == 1 else 0.0,
        min_deg=park_deg - draw(st.floats(0.0, 80.0)),
        max_deg=park_deg + draw(st.floats(0.001, 80.0)),
        max_rpm=draw(st.floats(1.0, 59.0)),
        servo_id=number_ * 10 + draw(st.integers(0, 9)),
        zero_tick=draw(st.floats(412.0, 612.0)),  # leaves the servo +-120 deg around joint 0
        sign=draw(st.sampled_from((-1, 1))),
    )


@st.composite
def box(draw: st.DrawFn) -> BoxConfig:
    """A box inside +-2 m: a centre within +-1.5 m and half-sizes of 0.01..0.5 m."""
    centre = [draw(st.floats(-1.5, 1.5)) for _ in range(3)]
    half = [draw(st.floats(0.01, 0.5)) for _ in range(3)]
    lo = (centre[0] - half[0], centre[1] - half[1], centre[2] - half[2])
    hi = (centre[0] + half[0], centre[1] + half[1], centre[2] + half[2])
    return BoxConfig(draw(TEXT), lo, hi)


@st.composite
def configs(draw: st.DrawFn) -> Config:
    """Valid configurations: every section varied, the arm always parkable in its region."""
    park = draw(st.tuples(*[st.floats(-100.0, 100.0)] * 3))
    arm = ArmConfig(
        j1=draw(joint(1, park[0])),
        j2=draw(joint(2, park[1])),
        j3=draw(joint(3, park[2])),
        park_deg=park,
    )
    # The first box holds any arm drawn above (reach <= 1.2 m, |d1| <= 0.5 m).
    first = BoxConfig(
        "outer",
        tuple(draw(st.floats(-2.0, -1.8)) for _ in range(3)),  # type: ignore[arg-type]
        tuple(draw(st.floats(1.8, 2.0)) for _ in range(3)),  # type: ignore[arg-type]
    )
    region = RegionConfig(
        allowed=(first, *draw(st.lists(box(), max_size=2))),
        keep_out=tuple(draw(st.lists(box(), max_size=2))),
    )
    try:
        return Config(
            arm=arm,
            region=region,
            mount=draw(section(MountConfig, "mount")),  # type: ignore[arg-type]
            mavlink=draw(section(MavlinkConfig, "mavlink")),  # type: ignore[arg-type]
            board=draw(section(BoardConfig, "board")),  # type: ignore[arg-type]
            control=draw(section(ControlConfig, "control")),  # type: ignore[arg-type]
            filter=draw(section(FilterConfig, "filter")),  # type: ignore[arg-type]
            log=draw(section(LogConfig, "log")),  # type: ignore[arg-type]
        )
    except ConfigError:
        # Cross-section rules (a keep-out box over the parked arm, reconnect min above max,
        # signing required without a key): redraw.
        assume(False)
        raise
