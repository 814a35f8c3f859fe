"""OpenSim XML documents as OpenSim 4.6 reads them: wrapped or bare roots, old versions.

A document is `<OpenSimDocument Version="N">` around one object (a Model, a tool setup, a
MarkerSet, an IKTaskSet), or that object alone as its root (a "bare root", as older OpenSim
GUIs and hand-written setups save them; OpenSim gives such files version 10500 and reads
their contents as they are). Read here: versions 20000 (OpenSim 2.x) to 40600, and bare roots.
What OpenSim 4.6 upgrades is upgraded alike, on a copy of the tree:
- an OpenSim 2.x `<IKTool>` (its first IKTrial) becomes an `<InverseKinematicsTool>` with
  constraint_weight 20 and accuracy 1e-4 (1e-5 for a bare IKTool root), as
  InverseKinematicsTool::updateFromXMLNode does;
- an object that names another file (`<IKTaskSet file="tasks.xml"/>`) takes that file's
  object, the path relative to the document's folder (OpenSim's inlined objects).
Model layouts (version 3: joints nested in bodies; version 4: a JointSet) are read by
osim.layouts; a bare `<Model>` is read in the layout its contents show.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path, PureWindowsPath

from roofing_pipeline.errors import ModelError

MIN_VERSION, MAX_VERSION = 20000, 40600
WRAPPER = "OpenSimDocument"
# The version OpenSim gives a bare root (XMLDocument::updateDocumentVersion).
BARE_ROOT_VERSION = 10500
# OpenSim's values for an upgraded IKTool (InverseKinematicsTool::updateFromXMLNode): its
# accuracy differs for a wrapped and a bare root.
_IKTOOL_CONSTRAINT_WEIGHT = "20.0"
_IKTOOL_ACCURACY = {False: "1e-4", True: "1e-5"}
UNASSIGNED = ("", "Unassigned")


class DocumentNote(UserWarning):
    """A file read in an older layout than OpenSim 4's, upgraded as OpenSim upgrades it."""


@dataclass(frozen=True)
class Document:
    """One parsed OpenSim document.

    tree: a copy wrapped in <OpenSimDocument> (bare roots too), upgrades applied.
    version: the file's Version; for a bare root the version its contents read as (40000
        for a Model with a JointSet, else 30000), `bare` says so.
    """

    path: Path
    tree: ET.ElementTree
    version: int
    bare: bool

    @property
    def object(self) -> ET.Element:
        """The document's object (its first element inside the wrapper)."""
        return self.tree.getroot()[0]

    def note(self) -> str | None:
        """A line naming the file and its older layout, or None for an OpenSim 4 document."""
        if self.bare:
            return (
                f"{self.path}: a bare <{self.object.tag}> root (no <{WRAPPER}> wrapper), read "
                "as OpenSim reads it"
            )
        if self.version < 40000:
            era = "2.x" if self.version < 30000 else "3.x"
            return (
                f"{self.path}: document version {self.version} (OpenSim {era} layout), read as "
                "OpenSim 4.6 upgrades it"
            )
        return None


def _parse(path: Path) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except FileNotFoundError:
        raise ModelError(f"{path}: file not found") from None
    except ET.ParseError as exc:
        raise ModelError(f"{path}: not a readable OpenSim XML document ({exc})") from None
    except OSError as exc:
        raise ModelError(f"{path}: cannot be read ({exc.strerror or exc})") from None


def _version(root: ET.Element, path: Path) -> int:
    try:
        version = int(root.get("Version", ""))
    except ValueError:
        raise ModelError(f"{path}: {WRAPPER} has no numeric Version") from None
    if not MIN_VERSION <= version <= MAX_VERSION:
        raise ModelError(
            f"{path}: document version {version} is not supported ({MIN_VERSION}-{MAX_VERSION}, "
            "OpenSim 2.x to 4.6); open and save it in OpenSim 4 first"
        )
    return version


def _bare_version(element: ET.Element) -> int:
    """The layout a bare root's contents show: version 4 models have a JointSet."""
    if element.tag == "Model":
        return 40000 if element.find("JointSet") is not None else 30000
    return 40000 if element.find(".//socket_parent_frame") is not None else 30000


def _upgrade_ik_tool(tool: ET.Element, path: Path, *, bare: bool) -> ET.Element:
    """An OpenSim 2.x IKTool as InverseKinematicsTool: its first IKTrial's properties move to
    the tool, with OpenSim's constraint weight and accuracy for upgraded files."""
    trial = tool.find("IKTrialSet/objects/IKTrial")
    if trial is None:
        raise ModelError(f"{path}: an old <IKTool> setup needs an IKTrialSet with an IKTrial")
    out = ET.Element("InverseKinematicsTool", dict(tool.attrib))
    for child in tool:
        if child.tag not in ("IKTrialSet", "optimizer_algorithm"):
            out.append(child)
    for child in trial:
        out.append(child)
    for tag, value in (
        ("constraint_weight", _IKTOOL_CONSTRAINT_WEIGHT),
        ("accuracy", _IKTOOL_ACCURACY[bare]),
    ):
        if out.find(tag) is None:
            ET.SubElement(out, tag).text = value
    return out


def _inline_files(element: ET.Element, folder: Path, seen: tuple[Path, ...]) -> None:
    """Replace, in place, each object that names a file (file="...") by that file's object."""
    named = [
        (parent, k, child)
        for parent in element.iter()
        for k, child in enumerate(parent)
        if child.get("file") and not len(child)
    ]
    for parent, k, child in named:
        name = child.get("file")
        target = resolve_file(name, folder)
        if target is None or target in seen:
            continue
        if not target.is_file():
            raise ModelError(f"{folder}: <{child.tag} file={name!r}>: no such file {target}")
        included = parse_document(target, seen=(*seen, target)).object
        if included.tag != child.tag:
            raise ModelError(f"{target}: holds a <{included.tag}>, not the <{child.tag}> named")
        parent[k] = included


def parse_document(
    path: str | Path,
    *,
    expect: tuple[str, ...] = (),
    note: bool = False,
    seen: tuple[Path, ...] = (),
) -> Document:
    """Read an OpenSim document (see module docstring); ModelError for what cannot be read.

    expect: object tags accepted (e.g. ("ScaleTool",)); empty accepts any.
    note: warn once (DocumentNote) when the file is in an older layout or a bare root.
    """
    path = Path(path)
    root = _parse(path)
    if root.tag == WRAPPER:
        version = _version(root, path)
        objects = [child for child in root if isinstance(child.tag, str)]
        if not objects:
            raise ModelError(f"{path}: the {WRAPPER} holds no object")
        element, bare = objects[0], False  # a tree of its own: parsed here, just now
    else:
        element, bare = root, True
        version = _bare_version(element)
    if element.tag == "IKTool":
        element = _upgrade_ik_tool(element, path, bare=bare)
    _inline_files(element, path.parent, (*seen, path.resolve()))
    if expect and element.tag not in expect:
        raise ModelError(
            f"{path}: holds a <{element.tag}>, not a {' or '.join(f'<{t}>' for t in expect)}"
        )
    wrapper = ET.Element(WRAPPER, {"Version": str(version)})
    wrapper.append(element)
    document = Document(path, ET.ElementTree(wrapper), version, bare)
    if note and document.note():
        warnings.warn(document.note(), DocumentNote, stacklevel=2)
    return document


def resolve_file(text: str | None, folder: Path) -> Path | None:
    """A file named in a setup, resolved as OpenSim resolves it: relative to the setup's
    folder; None for an empty or "Unassigned" name."""
    name = (text or "").strip()
    if name in UNASSIGNED:
        return None
    if "\\" in name and "/" not in name:
        name = PureWindowsPath(name).as_posix()  # a setup saved on Windows
    path = Path(name)
    return path if path.is_absolute() else (folder / path).resolve()


def file_name(text: str | None) -> str | None:
    """The bare file name of a setup's file entry (Windows or POSIX), None when unassigned."""
    name = (text or "").strip()
    if name in UNASSIGNED:
        return None
    return PureWindowsPath(name).name if "\\" in name else Path(name).name
