"""The component metadata files the arm serves by MAVLink FTP (mavlink.io "Component Metadata
Protocol"), and what COMPONENT_METADATA says of them.

- ``metadata/general.json``: COMP_METADATA_TYPE_GENERAL, the file COMPONENT_METADATA names; it
  lists the others with their MAVLink FTP URIs and CRC32s, after the schema
  ``component_metadata/general.schema.json`` of mavlink/mavlink (``version`` 1, ``vendorName``,
  ``modelName``, ``firmwareVersion``, ``metadataTypes``: ``type``, ``uri``, ``fileCrc``);
- ``metadata/parameters.json``: COMP_METADATA_TYPE_PARAMETER, after
  ``component_metadata/parameter.schema.json`` (``version`` 3; per parameter ``name``,
  ``type`` as it travels, ``shortDesc``, ``longDesc``, ``units``, ``default``, ``min``, ``max``,
  ``increment``, ``values``, ``rebootRequired``, ``group``): what QGroundControl and MAVSDK read;
- ``metadata/events.json``: COMP_METADATA_TYPE_EVENTS (:mod:`payload_ctrl.mavlink.events`).

The parameter and events files are also served xz-compressed (``.json.xz``: 2.4 kB for the
16.6 kB of parameters), and the general file names those: MAVSDK and QGroundControl inflate a
``.xz`` download (MAVSDK's ``extract_and_cache_file``, QGroundControl's
``QGCCompression::decompressIfNeeded``). The xz stream has a CRC32 check and a 64 KiB dictionary,
within what an embedded xz decoder takes. The plain files stay for people and MAVProxy's
``ftp get``.

Every CRC is :func:`~payload_ctrl.mavlink.ftp.ftp_crc32` of the file as served, the value the
FTP server's CalcFileCRC32 gives for it: a client keys its cache on it (MAVSDK's component
metadata cache tag is compid, type and CRC) and can check a download with it. The files are
built once at start, so their CRCs change only when what they describe changes.
"""

from __future__ import annotations

import json
import lzma
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from payload_ctrl.mavlink.ftp import VirtualTree, ftp_crc32
from payload_ctrl.mavlink.ids import MAV_PARAM_TYPE_REAL32

MSG_ID_COMPONENT_METADATA = 397
"""COMPONENT_METADATA, what MAVSDK 4.1's component metadata asks with MAV_CMD_REQUEST_MESSAGE
(not the older COMPONENT_INFORMATION, 395)."""
COMP_METADATA_TYPE_GENERAL = 0
COMP_METADATA_TYPE_PARAMETER = 1
COMP_METADATA_TYPE_EVENTS = 4
"""COMP_METADATA_TYPE values (common.xml)."""

GENERAL_PATH = "metadata/general.json"
PARAMETERS_PATH = "metadata/parameters.json"
EVENTS_PATH = "metadata/events.json"
"""Where each file is in the FTP tree."""

XZ_FILTERS = ({"id": lzma.FILTER_LZMA2, "dict_size": 1 << 16},)
"""LZMA2 with a 64 KiB dictionary: ample for these files, small for a decoder."""

PARAMETER_SCHEMA_VERSION = 3
"""``version`` of parameter.schema.json (its minimum)."""
GENERAL_SCHEMA_VERSION = 1
"""``version`` of general.schema.json (MAVSDK 4.1 reads only version 1)."""


@dataclass(frozen=True, slots=True)
class ParamMeta:
    """One parameter's documentation for a ground station (parameter.schema.json's fields).

    ``param_type`` is the MAV_PARAM_TYPE it travels as (INT32 or REAL32); ``values`` are
    (value, description) pairs of an enumerated parameter; ``increment`` None for none.
    """

    name: str
    param_type: int
    short_desc: str
    long_desc: str
    units: str
    default: float
    min_value: float
    max_value: float
    group: str
    reboot_required: bool
    increment: float | None = None
    values: tuple[tuple[float, str], ...] = field(default=())


def _number(x: float) -> int | float:
    return int(x) if float(x).is_integer() else x


def parameter_json(params: Sequence[ParamMeta]) -> bytes:
    """The parameter metadata file (parameter.schema.json, version 3)."""
    items = []
    for p in params:
        item: dict[str, object] = {
            "name": p.name,
            "type": "Float" if p.param_type == MAV_PARAM_TYPE_REAL32 else "Int32",
            "shortDesc": p.short_desc,
            "longDesc": p.long_desc,
            "units": p.units,
            "default": _number(p.default),
            "min": _number(p.min_value),
            "max": _number(p.max_value),
            "rebootRequired": p.reboot_required,
            "group": p.group,
        }
        if p.increment is not None:
            item["increment"] = _number(p.increment)
        if p.values:
            item["values"] = [{"value": _number(v), "description": d} for v, d in p.values]
        items.append(item)
    doc = {"version": PARAMETER_SCHEMA_VERSION, "parameters": items}
    return json.dumps(doc, separators=(",", ":")).encode("ascii")


def ftp_uri(compid: int, path: str) -> str:
    """The MAVLink FTP URI of ``path`` on component ``compid`` (``mftp://[;comp=50]path``, the
    form MAVSDK and QGroundControl take apart)."""
    return f"mftp://[;comp={compid}]{path}"


@dataclass(frozen=True, slots=True)
class ComponentIdentity:
    """What the general metadata says the component is (general.schema.json)."""

    vendor: str
    model: str
    firmware_version: str
    """``major.minor.patch``."""


def general_json(
    identity: ComponentIdentity, compid: int, files: Mapping[int, tuple[str, bytes]]
) -> bytes:
    """The general metadata file: ``files`` is {COMP_METADATA_TYPE: (path, content)}."""
    doc = {
        "version": GENERAL_SCHEMA_VERSION,
        "vendorName": identity.vendor,
        "modelName": identity.model,
        "firmwareVersion": identity.firmware_version,
        "metadataTypes": [
            {"type": kind, "uri": ftp_uri(compid, path), "fileCrc": ftp_crc32(data)}
            for kind, (path, data) in sorted(files.items())
        ],
    }
    return json.dumps(doc, separators=(",", ":")).encode("ascii")


@dataclass(frozen=True, slots=True)
class ComponentMetadata:
    """The files served and what COMPONENT_METADATA says: the general file's URI and CRC."""

    tree: VirtualTree
    general_uri: str
    general_crc: int


def xz(data: bytes) -> bytes:
    """``data`` as an xz file (CRC32 check, :data:`XZ_FILTERS`)."""
    return lzma.compress(
        data, format=lzma.FORMAT_XZ, check=lzma.CHECK_CRC32, filters=list(XZ_FILTERS)
    )


def component_metadata(
    identity: ComponentIdentity, compid: int, parameters: bytes, events: bytes
) -> ComponentMetadata:
    """The metadata of component ``compid``: its general file naming the parameter and events
    files (JSON, as built by :func:`parameter_json` and the events module), xz-compressed;
    the plain JSON is served beside them."""
    plain = {PARAMETERS_PATH: parameters, EVENTS_PATH: events}
    packed = {f"{path}.xz": xz(data) for path, data in plain.items()}
    files = {
        COMP_METADATA_TYPE_PARAMETER: (f"{PARAMETERS_PATH}.xz", packed[f"{PARAMETERS_PATH}.xz"]),
        COMP_METADATA_TYPE_EVENTS: (f"{EVENTS_PATH}.xz", packed[f"{EVENTS_PATH}.xz"]),
    }
    general = general_json(identity, compid, files)
    tree = VirtualTree({GENERAL_PATH: general, **plain, **packed})
    return ComponentMetadata(tree, ftp_uri(compid, GENERAL_PATH), ftp_crc32(general))
