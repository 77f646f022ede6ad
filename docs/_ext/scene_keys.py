"""The scene-key reference, read off the scene reader itself.

``phantoms.load.parse_scene`` reads every key through :class:`phantoms.reader.Section`
(``number``, ``choice``, ``boolean``, ``string``, ``vector``, ``section``, ``raw``).
This module wraps those accessors, parses a set of scenes that between them take every
branch of the reader (the bundled examples and variants of them), and records each key
asked for: its section, kind, unit, bounds, choices and default, and the ``Type`` of the
object it was asked in. The meanings come from ``docs/scene-keys.toml``; a key the reader
asks for without a meaning there, or a meaning for a key the reader never asks for, is
reported (a build error under ``-W``), so the reference cannot drift from the reader.
"""

from __future__ import annotations

import copy
import json
import re
import tempfile
import tomllib
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

ACCESSORS = ("number", "choice", "boolean", "string", "vector", "section", "raw")


@dataclass
class Key:
    """One key as the reader asks for it (merged over every call)."""

    path: str
    key: str
    kind: str
    info: dict
    types: set = field(default_factory=set)

    @property
    def name(self) -> str:
        """The dotted key, e.g. ``FEM.Model``."""
        return f"{self.path}.{self.key}" if self.path else self.key


def _norm_path(path: str) -> str:
    path = re.sub(r"\[\d+\]", "[i]", path)
    path = re.sub(r"\.Labels\.[^.]+", ".Labels.<label>", path)
    return re.sub(r"\.Rotation\[i\]", ".Rotation", path)


@contextmanager
def recording():
    """Wrap the :class:`Section` accessors; yield the dict of recorded keys."""
    from phantoms.reader import Section

    saved = {name: getattr(Section, name) for name in ACCESSORS}
    keys: dict[str, Key] = {}
    depth = [0]

    def wrap(name, original):
        def accessor(self, key, *args, **kwargs):
            if depth[0] == 0:
                path = _norm_path(self.path)
                k = "<label>" if path.endswith(".Labels") else key
                info = _info(name, args, kwargs)
                rec = keys.setdefault(f"{path}.{k}" if path else k, Key(path, k, name, info))
                if rec.kind == "raw" and name != "raw":  # a typed read beats a raw one
                    rec.kind, rec.info = name, info
                typ = self.data.get("Type") if isinstance(self.data, dict) else None
                if isinstance(typ, str):
                    rec.types.add(typ)
            depth[0] += 1
            try:
                return original(self, key, *args, **kwargs)
            finally:
                depth[0] -= 1
        return accessor

    for name, original in saved.items():
        setattr(Section, name, wrap(name, original))
    try:
        yield keys
    finally:
        for name, original in saved.items():
            setattr(Section, name, original)


def _info(name, args, kwargs) -> dict:
    names = {
        "number": ("default",),
        "choice": ("choices", "default"),
        "boolean": ("default",),
        "string": ("default",),
        "vector": ("names",),
        "section": ("required", "aliases"),
        "raw": ("required", "aliases"),
    }[name]
    info = dict(zip(names, args, strict=False))
    info.update(kwargs)
    return info


def _variants(root: Path) -> list[tuple[str, dict]]:
    """Scenes that between them take every branch of the reader."""
    examples = root / "examples"
    out = []
    for p in sorted(examples.glob("*.json")):
        out.append((str(p), json.loads(p.read_text(encoding="utf-8"))))
    base = json.loads((examples / "thesis_inclusion.json").read_text(encoding="utf-8"))

    def variant(edit):
        scene = copy.deepcopy(base)
        edit(scene)
        return str(examples / "thesis_inclusion.json"), scene

    def weighting(obj):
        return lambda s: s["Grid"].__setitem__("WeightingObject", obj)

    pos = {"x": 12.5, "y": 12.5, "z": 12.5}
    bg = {"Value": 1, "E": 50, "nu": 0.49}
    out += [
        variant(weighting({"Type": "Sphere", "Position": pos, "Radius": 3, "Background": bg})),
        variant(weighting({"Type": "Cube", "Position": pos, "Side": 4, "Value": 10})),
        variant(weighting({"Type": "Plane", "Height": 10})),
        variant(weighting({"Type": "Dicom", "Files": ["slice0.dcm"], "Background": bg})),
        variant(weighting({"Type": "Volume", "File": "breast_volume.nii.gz",
                           "Labels": {str(i): {"Value": 1} for i in range(1, 6)}})),
        variant(lambda s: (s.pop("Indentation", None), s.__setitem__("Force", 0.5))),
        variant(lambda s: s.__setitem__("FEM", {"Preset": "fast"})),
        variant(lambda s: s.__setitem__("Imaging", {"Pixels": {"Lateral": 64, "Axial": 64}})),
        variant(lambda s: s.__setitem__("Imaging", {"Probe": "L11-5v"})),
        variant(lambda s: s["AcquisitionZone"].__setitem__(
            "Rotation", [{"Angle": -90, "Axis": {"x": 0, "y": 0, "z": 1}},
                         {"Angle": 10, "Axis": {"x": 1, "y": 0, "z": 0}}])),
    ]
    return out


def read_keys(root: Path) -> dict[str, Key]:
    """Parse every variant scene under the recorder and return the keys asked for."""
    from phantoms.errors import SceneError
    from phantoms.load import parse_scene

    with recording() as keys, tempfile.TemporaryDirectory(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for source, data in _variants(root):
            try:
                parse_scene(data, source)
            except (SceneError, OSError, ValueError):
                pass  # e.g. the Dicom variant's file: its keys were asked before the read
    return keys


def _code(text) -> str:
    return f"`{text}`"


def _value(k: Key) -> str:
    i = k.info
    unit = i.get("unit") or ""
    if k.kind == "number":
        what = "whole number" if i.get("integer") else "number"
        bounds = []
        if i.get("positive"):
            bounds.append("> 0")
        if i.get("minimum") is not None:
            bounds.append(f">= {i['minimum']:g}")
        return " ".join([what, *( [f"({unit})"] if unit else []), *bounds])
    if k.kind == "choice":
        return "one of " + ", ".join(_code(f'"{c}"') for c in i.get("choices", ()))
    if k.kind == "boolean":
        return "`true` / `false`"
    if k.kind == "string":
        return "string"
    if k.kind == "vector":
        names = i.get("names", ("x", "y", "z"))
        unit = i.get("unit", "mm")
        return "{" + ", ".join(names) + "}" + (f" ({unit})" if unit else "")
    if k.kind == "section":
        return "object {...}"
    return "JSON value (see meaning)"


def _default(k: Key) -> str:
    i = k.info
    if i.get("required") or (k.kind in ("vector", "section", "raw") and i.get("required", True)):
        return "**required**"
    d = i.get("default")
    if d is None or d == "":
        return "-"
    if isinstance(d, bool):
        return _code(str(d).lower())
    if isinstance(d, str):
        return _code(f'"{d}"')
    return _code(f"{d:g}" if isinstance(d, float) else d)


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render(root: Path, descriptions: Path) -> tuple[str, list[str]]:
    """The reference as MyST Markdown, and the problems found (one line each)."""
    keys = read_keys(root)
    meanings = tomllib.loads(descriptions.read_text(encoding="utf-8"))
    problems = [f"scene key {name!r} is read by phantoms/ but has no meaning in "
                f"{descriptions.name}: add one" for name in keys if name not in meanings]
    problems += [f"{descriptions.name}: {name!r} is not a key the scene reader asks for "
                 "(renamed or removed?): fix or drop it" for name in meanings if name not in keys]
    sections: dict[str, list[Key]] = {}
    for k in keys.values():
        sections.setdefault(k.path, []).append(k)
    lines = []
    for path in sorted(sections, key=lambda p: (p.count("."), p) if p else (-1, "")):
        title = path or "top level"
        label = "scene-" + (re.sub(r"[^a-z0-9]+", "-", path.lower()).strip("-") or "top")
        lines += ["", f"({label})=", f"### `{title}`" if path else f"### {title}", "",
                  "| key | value | default | meaning |", "|---|---|---|---|"]
        for k in sections[path]:
            types = sorted(k.types)
            scope = ""
            if path.endswith("WeightingObject") or path.endswith("GeomObj[i]"):
                if types and k.key != "Type":
                    scope = " *(" + ", ".join(types) + ")*"
            lines.append(f"| `{k.key}`{scope} | {_cell(_value(k))} | {_cell(_default(k))} | "
                         f"{_cell(meanings.get(k.name, ''))} |")
    head = [f"<!-- generated by docs/_ext/scene_keys.py from phantoms/ ({len(keys)} keys): "
            "do not edit -->"]
    return "\n".join(head + lines) + "\n", problems
