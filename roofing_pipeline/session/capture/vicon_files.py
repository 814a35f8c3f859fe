"""Vicon's trial and subject files: .Trial.enf (trial information), .mp and .vsk (subject).

- ENF: INI-like text, `[SECTION]` headers and `KEY=value` lines; a trial's type is in
  `[TRIAL_INFO]` (`TYPE=Static`, or pyCGM2's `TrialType=Static`), while `[Node Information]`
  `TYPE=TRIAL` is the database node's kind and is not read. Lines of other shapes (Eclipse
  leaves some starting with '=') are skipped, as pyCGM2 does.
- MP: `$Name = value` lines (Nexus: `$Bodymass = 72.5`, `$Height = 1780`, mm), BodyLanguage
  comments `{* ... *}` allowed.
- VSK: XML, `<StaticParameter NAME="Bodymass" VALUE="72.5" .../>` (Height in mm).
A file that cannot be read as its kind is an InputFileError naming it.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

from roofing_pipeline.errors import InputFileError
from roofing_pipeline.session.capture.conventions import (
    RATE_RATIO_KEYS,
    STATIC_TYPE,
    SYNC_OFFSET_KEYS,
    TYPE_KEYS,
    has_word,
)
from roofing_pipeline.session.capture.records import SubjectParameters, TrialInfo

_MM_PER_M = 1000.0
_SECTION = re.compile(r"^\s*\[(?P<name>[^\]]*)\]\s*$")
_ENTRY = re.compile(r"^\s*(?P<key>[^=;#]+?)\s*=\s*(?P<value>.*?)\s*$")
_MP_ENTRY = re.compile(r"^\s*\$(?P<key>[A-Za-z_][\w]*)\s*=\s*(?P<value>[^{;]*)")
_MP_COMMENT = re.compile(r"\{\*.*?\*\}", re.DOTALL)


def _text(path: Path) -> str:
    """The file's text (UTF-8, UTF-16 with its mark, else Latin-1); InputFileError when it
    cannot be read or holds binary data."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputFileError(path, f"cannot be read ({exc.strerror or exc})") from None
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        text = raw.decode("utf-16", errors="replace")
    else:
        try:
            text = raw.decode("utf-8-sig")
        except UnicodeDecodeError:
            text = raw.decode("latin-1")
    if "\x00" in text:
        raise InputFileError(path, "not a text file (it holds binary data)")
    return text


def _key(text: str) -> str:
    return re.sub(r"[\s_\-]", "", text).upper()


def enf_sections(path: Path) -> dict[str, dict[str, tuple[str, str]]]:
    """{SECTION: {KEY: (the key as written, value)}}, SECTION and KEY in capitals without
    '_', ' ' or '-'; InputFileError for a file with text but no section."""
    sections: dict[str, dict[str, tuple[str, str]]] = {}
    current: dict[str, tuple[str, str]] | None = None
    lines = [line for line in _text(path).splitlines() if line.strip()]
    for line in lines:
        header = _SECTION.match(line)
        if header:
            current = sections.setdefault(_key(header["name"]), {})
            continue
        entry = _ENTRY.match(line)
        if entry and current is not None:
            value = entry["value"].strip().strip('"')
            current.setdefault(_key(entry["key"]), (entry["key"].strip(), value))
    if lines and not sections:
        raise InputFileError(path, "not a Vicon trial file: no [SECTION] header")
    return sections


def _number(path: Path, key: str, text: str, *, positive: bool) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InputFileError(path, f"{key} is not a number: {text!r}") from None
    if not math.isfinite(value) or (positive and value <= 0):
        must = "a number > 0" if positive else "a finite number"
        raise InputFileError(path, f"{key} must be {must}, got {text!r}")
    return value


def _first(info: dict[str, tuple[str, str]], keys: tuple[str, ...]) -> tuple[str, str] | None:
    """(key as written, value) of the first of `keys` given a value."""
    for key in keys:
        if info.get(key, ("", ""))[1].strip():
            return info[key][0], info[key][1].strip()
    return None


def read_enf(path: str | Path) -> TrialInfo:
    """The type and video sync a Nexus trial file declares (records.TrialInfo)."""
    path = Path(path)
    info = enf_sections(path).get("TRIALINFO", {})
    kind, declared, type_key = None, "", ""
    found = _first(info, TYPE_KEYS)
    if found:
        type_key, declared = found
        kind = "static" if has_word(STATIC_TYPE, declared) else "motion"
    sync = [_first(info, keys) for keys in (SYNC_OFFSET_KEYS, RATE_RATIO_KEYS)]
    offset = _number(path, sync[0][0], sync[0][1], positive=False) if sync[0] else None
    ratio = _number(path, sync[1][0], sync[1][1], positive=True) if sync[1] else None
    keys = tuple(s[0] if s else "" for s in sync)
    return TrialInfo(path, kind, declared, type_key, offset, ratio, keys)


def _measurements(path: Path, values: dict[str, str], keys: tuple[str, str]) -> SubjectParameters:
    """Mass (kg) and height (mm -> m) from {KEY: text}; 0 (Nexus's blank) counts as none."""
    found = {}
    for key, label in (("BODYMASS", "Bodymass"), ("HEIGHT", "Height")):
        text = values.get(key, "").strip().strip('"')
        value = _number(path, label, text, positive=False) if text else 0.0
        if value < 0:
            raise InputFileError(path, f"{label} must not be negative, got {text!r}")
        found[key] = value if value > 0 else None
    height_mm = found["HEIGHT"]
    height_m = None if height_mm is None else height_mm / _MM_PER_M
    return SubjectParameters(path, found["BODYMASS"], height_m, *keys)


def read_mp(path: str | Path) -> SubjectParameters:
    """A Nexus model-parameters file's $Bodymass (kg) and $Height (mm)."""
    path = Path(path)
    text = _MP_COMMENT.sub("", _text(path))
    values = {}
    for line in text.splitlines():
        entry = _MP_ENTRY.match(line)
        if entry:
            values.setdefault(_key(entry["key"]), entry["value"].strip())
    if text.strip() and not values:
        raise InputFileError(path, "not a Vicon model-parameters file: no `$Name = value` line")
    return _measurements(path, values, ("$Bodymass", "$Height"))


def read_vsk(path: str | Path) -> SubjectParameters:
    """A Vicon skeleton's StaticParameter Bodymass (kg) and Height (mm)."""
    path = Path(path)
    _text(path)  # binary data refused as for the other files
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise InputFileError(path, f"not a readable Vicon skeleton (XML: {exc})") from None
    values = {}
    for element in root.iter():
        if element.tag.rsplit("}", 1)[-1] == "StaticParameter" and element.get("NAME"):
            values.setdefault(_key(element.get("NAME", "")), element.get("VALUE", ""))
    return _measurements(path, values, ("Bodymass", "Height"))


def read_subject_file(path: Path) -> SubjectParameters:
    """A .mp or .vsk subject file, by suffix."""
    return read_vsk(path) if path.suffix.lower() == ".vsk" else read_mp(path)
