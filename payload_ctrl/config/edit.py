"""The user's configuration file after a parameter change: only the changed values are rewritten.

The file is the user's: its comments, order, blank lines, quoting and the keys it leaves out stay
as they were written (tomlkit edits the parsed document in place). A changed value is written
where the file has it; a setting the file does not name yet is added to its table (made if
needed). A list of boxes the file does not name is written whole, since a list in a file replaces
the default list.

Every update is checked before anything is written: the edited text must read back as exactly
the new configuration, else nothing is written (e.g. the file was edited by hand since it was
read). The previous file is kept as ``<file>.bak``; both are replaced atomically (temporary file,
fsync, rename), so a power cut leaves the old file or the new one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import tomlkit
from tomlkit.exceptions import TOMLKitError
from tomlkit.items import DottedKey, SingleKey

from payload_ctrl.atomic_file import write_text_atomic
from payload_ctrl.config.keys import config_items, config_value
from payload_ctrl.config.load import load_config_text
from payload_ctrl.config.schema import Config
from payload_ctrl.errors import ConfigError

BACKUP_SUFFIX = ".bak"
"""The previous file is kept beside it under its name plus this suffix."""


def backup_path(path: Path) -> Path:
    """Where the previous version of the configuration file at ``path`` is kept."""
    return path.with_name(path.name + BACKUP_SUFFIX)


def update_config_file(path: Path, old: Config, new: Config) -> None:
    """Write what differs between ``old`` and ``new`` into the file at ``path``, keeping the rest.

    A missing file is created holding only the changed settings.

    Raises
    ------
    OSError
        The file or its backup cannot be read or written (nothing is replaced then).
    ConfigError
        The file does not read as the configuration it should hold once edited (it changed
        since it was read, or holds something this update cannot place); nothing is written.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        text = None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not UTF-8 text; not overwritten") from None
    try:
        same = load_config_text(text or "", str(path)) == old
    except ConfigError as err:
        raise ConfigError(f"{err}; not overwritten") from None
    if not same:
        raise ConfigError(f"{path}: changed since it was read; not overwritten")
    why = ""
    for dotted in (False, True):  # new keys under [table] headers, else as dotted keys
        try:
            edited = _edited(text or "", old, new, dotted=dotted)
            if load_config_text(edited, str(path)) == new:
                break
            why = "the edit reads back otherwise"
        except (TOMLKitError, RecursionError, TypeError, ValueError) as err:
            why = str(err)  # ConfigError is a ValueError: an edit that does not read back
    else:
        raise ConfigError(f"{path}: cannot be edited in place ({why}); not overwritten")
    if text is not None:
        write_text_atomic(backup_path(path), text)
    write_text_atomic(path, edited)


def _edited(text: str, old: Config, new: Config, *, dotted: bool) -> str:
    """``text`` with the settings that differ between ``old`` and ``new`` set to ``new``'s."""
    doc = tomlkit.parse(text)
    was = config_items(old)
    for key, value in config_items(new).items():
        if was.get(key) != value:
            _put(doc, key, value, new, dotted=dotted)
    return tomlkit.dumps(doc)


def _put(doc: tomlkit.TOMLDocument, key: str, value: object, new: Config, *, dotted: bool) -> None:
    """Set the setting at dotted ``key`` (as :func:`config_items` names it) in ``doc``.

    A table the file lacks is made under its own header, or with ``dotted`` named by a dotted
    key in the nearest table the file has (``j2.max_deg = 96.0`` under ``arm``), which fits
    files written with dotted keys or inline tables.
    """
    node: Any = doc
    parts = key.replace("]", "").replace("[", ".").split(".")
    for i, part in enumerate(parts[:-1]):
        if part.isdigit():
            node = node[int(part)]
            continue
        if part not in node:
            if parts[i + 1].isdigit():  # a list of boxes the file does not name: all of it
                list_key = ".".join(parts[: i + 1])
                node[part] = _boxes(config_value(new, list_key))
                return
            if dotted and node is not doc and "[" not in key:
                node.append(DottedKey([SingleKey(p) for p in parts[i:]]), _toml(value))
                return
            node[part] = tomlkit.table(is_super_table=i + 2 < len(parts))
        node = node[part]
    name = parts[-1]
    if isinstance(value, tuple) and value and isinstance(node.get(name), list):
        items = node[name]
        if len(items) == len(value):
            for i, item in enumerate(value):
                if items[i] != item:
                    items[i] = item  # the array keeps its layout
            return
    node[name] = _toml(value)


def _toml(value: object) -> object:
    """A setting's value as tomlkit takes it (a 3-vector as an array)."""
    return list(value) if isinstance(value, tuple) else value


def _boxes(boxes: object) -> tomlkit.items.AoT:
    """An array of tables ``[[...]]`` holding ``boxes`` (BoxConfig: name, lo, hi)."""
    assert isinstance(boxes, tuple)
    aot = tomlkit.aot()
    for box in boxes:
        table = tomlkit.table()
        table["name"] = box.name
        table["lo"] = list(box.lo)
        table["hi"] = list(box.hi)
        aot.append(table)
    return aot
