"""Preflight of the files: the recording directory writable (probed), the signing key usable
(read as ``run`` reads it)."""

from __future__ import annotations

import os
import time
from pathlib import Path

from payload_ctrl.app.preflight.findings import CheckVerdict, Finding
from payload_ctrl.app.writable import check_output_stem
from payload_ctrl.config import Config
from payload_ctrl.errors import PayloadCtrlError
from payload_ctrl.mavlink.signing import KeyFileError, signing_from_key_file


def judge_files(config: Config) -> list[Finding]:
    """The recording directory writable (probed), the signing key usable."""
    findings = []
    stem = config.log.tlog_path
    if not stem:
        findings.append(
            Finding("recording", CheckVerdict.SKIP, "log.tlog_path is empty: no recording")
        )
    else:
        try:
            check_output_stem(stem)
            where = Path(stem).parent.resolve()
            findings.append(Finding("recording", CheckVerdict.PASS, f"{where} is writable"))
        except PayloadCtrlError as exc:
            findings.append(
                Finding(
                    "recording",
                    CheckVerdict.FAIL,
                    str(exc),
                    "make the directory and give the service user write access"
                    " (systemd: LogsDirectory=, docs/deploy/)",
                )
            )
    key = config.mavlink.signing_key_file
    if not key:
        findings.append(
            Finding(
                "signing key",
                CheckVerdict.SKIP if not config.mavlink.signing_required else CheckVerdict.FAIL,
                "mavlink.signing_key_file is empty: no signing",
            )
        )
    else:
        findings.append(judge_signing_key(Path(key), config.mavlink.signing_required))
    return findings


def judge_signing_key(key: Path, required: bool) -> Finding:
    """The key, and the timestamp and streams files beside it, read as ``run`` reads them (it
    refuses what fails here); a warning when others can read the key or its directory cannot
    be written (the timestamp is not saved then)."""
    warnings: list[tuple[str, str]] = []

    def warn(reason: str, fix: str) -> None:
        warnings.append((reason, fix))

    try:
        signing_from_key_file(key, required=required, unix_time_s=time.time(), warn=warn)
    except KeyFileError as exc:
        return Finding("signing key", CheckVerdict.FAIL, exc.reason, exc.fix)
    except PayloadCtrlError as exc:
        return Finding("signing key", CheckVerdict.FAIL, str(exc), "fix mavlink.signing_key_file")
    if not os.access(key.resolve().parent, os.W_OK):
        warnings.append(
            (
                f"{key}: its directory is not writable (timestamp file)",
                "let the service user write the key's directory",
            )
        )
    if warnings:
        reasons, fixes = zip(*warnings, strict=True)
        return Finding("signing key", CheckVerdict.WARN, "; ".join(reasons), "; ".join(fixes))
    return Finding("signing key", CheckVerdict.PASS, f"{key} is a valid key, mode and owner safe")
