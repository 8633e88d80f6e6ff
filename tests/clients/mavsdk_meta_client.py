"""MAVSDK 4.1, unmodified, reading what the arm says of itself (tests only): one JSON line a step.

    python -m tests.clients.mavsdk_meta_client --url udpout://127.0.0.1:PORT SCENARIO

``metadata``  ComponentMetadata.request_component(50): the PARAMETER and EVENTS metadata as
              MAVSDK parsed them; Param.get_all_params on the arm; Ftp on the arm: list the
              metadata folder, download each file (burst), compare each with its CRC32.
``events``    Events, with the arm's metadata requested: says ``ready`` once the metadata is
              in, then each event MAVSDK reports (its text from the metadata), until stdin
              closes.

Run in a child process, as tests/clients/mavsdk_client.py is (libmavsdk is in-process).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from mavsdk.plugins.component_metadata.component_metadata import (
    ComponentMetadata,
    ComponentMetadataError,
    MetadataType,
)
from mavsdk.plugins.events.events import Events
from mavsdk.plugins.ftp.ftp import Ftp, FtpError, FtpResult

from tests.clients.mavsdk_client import ARM_COMPID, arm_param, connect, emit


def wait_metadata(
    meta: ComponentMetadata, kinds: tuple[Any, ...], timeout_s: float
) -> dict[str, Any]:
    """Each metadata type of ``kinds`` as MAVSDK has it (JSON text), or the last error."""
    deadline = time.monotonic() + timeout_s
    got: dict[str, Any] = {}
    while time.monotonic() < deadline and not all(kind.name in got for kind in kinds):
        for kind in kinds:
            if kind.name in got:
                continue
            try:
                got[kind.name] = meta.get_metadata(ARM_COMPID, kind).json_metadata
            except ComponentMetadataError as exc:  # the latest: NOT_REQUESTED at first
                got.setdefault("errors", {})[kind.name] = exc.result.name
        time.sleep(0.2)
    return got


def metadata(system: Any) -> None:
    meta = ComponentMetadata(system)
    meta.request_component(ARM_COMPID)
    started = time.monotonic()
    got = wait_metadata(meta, (MetadataType.PARAMETER, MetadataType.EVENTS), 30.0)
    for kind in ("PARAMETER", "EVENTS"):
        text = got.get(kind)
        emit(
            "metadata",
            kind=kind,
            result="SUCCESS" if text else got.get("errors", {}).get(kind, "NONE"),
            json=json.loads(text) if text else None,
            seconds=round(time.monotonic() - started, 3),
        )
    every = arm_param(system).get_all_params()
    emit(
        "params",
        ints={p.name: p.value for p in every.int_params},
        floats={p.name: p.value for p in every.float_params},
    )
    ftp = Ftp(system)
    ftp.set_target_compid(ARM_COMPID)
    try:
        listing = ftp.list_directory("/metadata")
        emit("list", result="SUCCESS", entries=[str(e.name) for e in listing.entries])
        names = [str(e.name) for e in listing.entries]
    except FtpError as exc:
        emit("list", result=exc.result.name)
        names = []
    with tempfile.TemporaryDirectory(prefix="mavsdk-ftp-") as tmp:
        for name in names:
            done = threading.Event()
            outcome: dict[str, str] = {}

            def on_progress(
                result: FtpResult,
                _data: Any,
                _user: Any,
                outcome: dict[str, str] = outcome,
                done: threading.Event = done,
            ) -> None:
                if result != FtpResult.NEXT:
                    outcome["result"] = result.name
                    done.set()

            start = time.monotonic()
            ftp.download_async(f"/metadata/{name}", tmp, True, on_progress)
            done.wait(30.0)
            local = Path(tmp) / name
            try:
                same = ftp.are_files_identical(str(local), f"/metadata/{name}")
            except FtpError as exc:
                same = exc.result.name
            emit(
                "download",
                name=name,
                result=outcome.get("result", "TIMEOUT"),
                size=local.stat().st_size if local.exists() else None,
                text=local.read_text(encoding="ascii")
                if local.exists() and name.endswith(".json")
                else None,
                crc_identical=same,
                seconds=round(time.monotonic() - start, 3),
            )


def events(system: Any) -> None:
    plugin = Events(system)

    def on_event(event: Any, _user: Any) -> None:
        emit(
            "event",
            compid=event.compid,
            message=event.message,
            description=event.description,
            log_level=event.log_level.name,
            namespace=event.event_namespace,
            name=event.event_name,
        )

    plugin.subscribe_events(on_event)
    meta = ComponentMetadata(system)
    meta.request_component(ARM_COMPID)
    got = wait_metadata(meta, (MetadataType.EVENTS,), 60.0)
    emit("ready", events_metadata="EVENTS" in got, errors=got.get("errors"))
    time.sleep(1.5)  # the events handler made from the metadata takes the next sequence
    emit("listening")
    sys.stdin.read()  # until the test closes it


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--url", required=True)
    parser.add_argument("scenario", choices=("metadata", "events"))
    args = parser.parse_args()
    mavsdk, system = connect(args.url, autopilot=False)
    emit("connected", components=sorted(system.component_ids()))
    {"metadata": metadata, "events": events}[args.scenario](system)
    emit("end")
    mavsdk.destroy()
    sys.stdout.flush()


if __name__ == "__main__":
    main()
