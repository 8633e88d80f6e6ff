"""The dialect: the committed module matches the XML, ids are private, enums match the core's."""

import filecmp
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import pytest

from mavlink_defs import generate
from payload_ctrl.core.events import ArmState, MagnetAction, MagnetState, Refusal, TargetFrame
from payload_ctrl.mavlink import ids
from payload_ctrl.mavlink.status import PayloadStatusFlags

ROOT = ET.parse(generate.DIALECT_XML).getroot()
ROOT_TEXT = generate.DIALECT_XML.read_text()


def enum_values(name: str) -> dict[str, int]:
    node = ROOT.find(f"./enums/enum[@name='{name}']")
    assert node is not None, name
    prefix = name + "_"
    return {
        str(e.get("name")).removeprefix(prefix): int(str(e.get("value")))
        for e in node.findall("entry")
    }


def test_committed_module_is_what_mavgen_makes_from_the_xml(tmp_path):
    fresh = generate.generate(tmp_path)
    committed = generate.GENERATED_DIR / "payload_ctrl.py"
    assert filecmp.cmp(fresh, committed, shallow=False), (
        "mavlink_defs/generated is stale: run python -m mavlink_defs.generate"
    )


def test_a_changed_xml_gives_a_different_module(tmp_path, monkeypatch):
    # The comparison above can fail: an edited dialect generates different code.
    for name in ("common.xml", "standard.xml", "minimal.xml"):
        (tmp_path / name).write_bytes((generate.DEFS_DIR / name).read_bytes())
    xml = generate.DIALECT_XML.read_text().replace('id="54101"', 'id="54102"')
    (tmp_path / "payload_ctrl.xml").write_text(xml)
    monkeypatch.setattr(generate, "DIALECT_XML", tmp_path / "payload_ctrl.xml")
    fresh = generate.generate(tmp_path / "out")
    assert not filecmp.cmp(fresh, generate.GENERATED_DIR / "payload_ctrl.py", shallow=False)


def test_generated_module_is_wire_protocol_2():
    from mavlink_defs.generated import payload_ctrl as dialect

    assert dialect.WIRE_PROTOCOL_VERSION == "2.0"
    assert dialect.MAVLINK_MSG_ID_PAYLOAD_ARM_STATUS == 54101


def test_includes_resolve_next_to_the_dialect():
    include = ROOT.find("include")
    assert include is not None and include.text == "common.xml"
    for name in ("common.xml", "standard.xml", "minimal.xml"):
        assert (generate.DEFS_DIR / name).is_file()


@pytest.mark.parametrize(
    ("xml_enum", "py_enum"),
    [
        ("PAYLOAD_ARM_STATE", ArmState),
        ("PAYLOAD_MAGNET_STATE", MagnetState),
        ("PAYLOAD_MAGNET_ACTION", MagnetAction),
        ("PAYLOAD_REFUSAL", Refusal),
        ("PAYLOAD_STATUS_FLAGS", PayloadStatusFlags),
    ],
)
def test_enums_match_the_core_value_for_value(xml_enum, py_enum):
    members: Any = py_enum
    skip_none = xml_enum == "PAYLOAD_STATUS_FLAGS"  # IntFlag's zero is not a bit
    expected = {m.name: int(m.value) for m in members if not (skip_none and m.name == "NONE")}
    assert enum_values(xml_enum) == expected


def test_frames_are_the_mav_frame_numbers_and_cover_every_core_frame():
    frames = enum_values("PAYLOAD_FRAME")
    assert frames == {"LOCAL_NED": 1, "BODY_FRD": 12, "LEVEL": 20}
    assert {f.name for f in TargetFrame} == set(frames)
    assert {ids.FRAME_BY_NUMBER[v].name for v in frames.values()} == set(frames)


def test_ids_are_private_and_match_the_component():
    taken_msgs = [(0, 12999), (50000, 50099), (52000, 52609), (53000, 53999), (60000, 60099)]
    for msg in ROOT.findall("./messages/message"):
        if msg.get("name") in STANDARD_CRC_EXTRA:
            continue
        mid = int(str(msg.get("id")))
        assert mid > 255
        assert not any(lo <= mid <= hi for lo, hi in taken_msgs), msg.get("name")
    taken_cmds = [(0, 40999), (42000, 43999), (60000, 60099)]
    commands = enum_values("MAV_CMD")
    for name, value in commands.items():
        assert not any(lo <= value <= hi for lo, hi in taken_cmds), name
        assert getattr(ids, f"MAV_CMD_{name}") == value
    assert (ids.MSG_ID_PAYLOAD_ARM_TARGET, ids.MSG_ID_PAYLOAD_ARM_STATUS) == (54100, 54101)


STANDARD_CRC_EXTRA = {
    "COMPONENT_METADATA": 182,
    "EVENT": 160,
    "CURRENT_EVENT_SEQUENCE": 106,
    "REQUEST_EVENT": 33,
    "RESPONSE_EVENT_ERROR": 77,
}
"""Standard messages the dialect carries because pymavlink 2.4.50's common.xml lacks them, with
the CRC_EXTRA of the C library's headers (``MAVLINK_MSG_ID_*_CRC``) every other end uses."""


def test_standard_messages_carried_by_the_dialect_keep_their_wire_identity():
    from mavlink_defs.generated import payload_ctrl as dialect

    for name, crc_extra in STANDARD_CRC_EXTRA.items():
        cls = getattr(dialect, f"MAVLink_{name.lower()}_message")
        assert cls.crc_extra == crc_extra, name


def test_generated_module_imports_no_dialect_from_the_environment():
    text = Path(generate.GENERATED_DIR / "payload_ctrl.py").read_text()
    assert "MAVLINK_DIALECT" not in text


def test_the_dialect_is_versioned_past_what_mavgen_gives_an_unversioned_xml(tmp_path):
    from pymavlink.generator import mavparse

    bare = tmp_path / "bare.xml"
    bare.write_text("<mavlink><messages></messages></mavlink>")
    assert (
        mavparse.MAVXML(str(bare)).version == generate.UNVERSIONED == generate.dialect_version(bare)
    )
    # PAYLOAD_MAGNET_ACTION_RELEASE moved from 2 (GRIPPER_ACTION_HOLD's number) to 3
    assert generate.dialect_version() == 3 > generate.UNVERSIONED
    assert mavparse.MAVXML(str(generate.DIALECT_XML)).version == 3


def test_the_dialect_tool_names_the_version_and_an_older_copys(tmp_path, monkeypatch):
    import argparse
    import io

    from payload_ctrl.tools import dialect as tool

    old = ROOT_TEXT.replace("  <version>3</version>\n", "")
    assert old != ROOT_TEXT
    (tmp_path / "payload_ctrl.xml").write_text(old)
    monkeypatch.setattr(tool, "pymavlink_dialect_dirs", lambda: [tmp_path, tmp_path / "none"])
    out = io.StringIO()
    assert tool.run(argparse.Namespace(install=False), out) == 0
    lines = out.getvalue().splitlines()
    assert lines[0] == f"xml {generate.DIALECT_XML} (version 3)"
    assert f"pymavlink {tmp_path}: not installed (it holds version 2)" in lines
    assert f"pymavlink {tmp_path / 'none'}: not installed" in lines
