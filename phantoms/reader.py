"""A small validating reader over nested JSON dictionaries.

Every accessor knows the dotted path of the value it reads, so every error names
the file, the field and what is allowed.
"""

from __future__ import annotations

import math
import warnings

from phantoms.errors import SceneError, SceneWarning


def _close_matches(word, possibilities, n, cutoff):
    """``difflib.get_close_matches``, imported on first use.

    Only a scene with an unknown or missing key needs it: ``sonofem scatterers``
    starts without it.
    """
    import difflib

    return difflib.get_close_matches(word, possibilities, n=n, cutoff=cutoff)


def _norm(key: str) -> str:
    return "".join(ch for ch in key.lower() if ch.isalnum())


SYNONYMS = {
    "E": ("young", "youngs", "youngsmodulus", "youngmodulus", "modulus", "emodulus", "ekpa",
          "stiffness", "elasticity"),
    "nu": ("poisson", "poissons", "poissonratio", "poissonsratio"),
    "Value": ("weight", "echogenicity", "intensity", "amplitude"),
    "Size": ("radius", "side", "diameter", "thickness"),
    "Force": ("forcen", "load"),
    "Indentation": ("depth", "indentationmm", "displacement"),
}
"""Names users write for a known key that spelling distance cannot find (``Youngs`` -> ``E``)."""


def closest_key(key: str, known) -> str | None:
    """The known key ``key`` most likely meant: same letters, a synonym, or difflib's best."""
    known = list(known)
    for k in known:
        if _norm(k) == _norm(key):
            return k
    for canonical, names in SYNONYMS.items():
        if canonical in known and _norm(key) in names:
            return canonical
    close = _close_matches(key, known, n=1, cutoff=0.6)
    return close[0] if close else None


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


class Section:
    """A JSON object being read, with its dotted path and the scene's source name.

    Parameters
    ----------
    data : dict
        The JSON object.
    path : str
        Dotted path of this object in the scene ("" at the top level).
    source : str
        File name, used in messages.
    strict : bool
        Every unknown key is an error (sections whose keys change the physics:
        GeomObj, Background, FEM, Imaging, AcquisitionZone); otherwise only an
        unknown key close to a known one (a likely typo) is an error.
    lenient : bool
        The user opted out (scene ``"Lenient": true`` or ``--lenient``): unknown
        keys are warnings only. Inherited by sub-sections.
    """

    def __init__(self, data, path: str, source: str, *, strict: bool = False,
                 lenient: bool = False):
        if not isinstance(data, dict):
            raise SceneError(
                f"must be a JSON object {{...}}, got {_show(data)}", path or None, source
            )
        self.data = data
        self.path = path
        self.source = source
        self.strict = strict
        self.lenient = lenient
        self.used: set[str] = set()
        self.asked: list[str] = []

    def field(self, key: str) -> str:
        """Dotted path of ``key`` inside this section."""
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str | None, message: str) -> SceneError:
        """A :class:`SceneError` about ``key`` of this section."""
        return SceneError(message, self.field(key) if key else (self.path or None), self.source)

    def _near_miss(self, key: str) -> str | None:
        present = [k for k in self.data if k not in self.used]
        for k in present:
            if _norm(k) == _norm(key):
                return k
        close = _close_matches(key, present, n=1, cutoff=0.75)
        return close[0] if close else None

    def has(self, key: str) -> bool:
        """Whether ``key`` is present (exact spelling)."""
        return key in self.data

    def raw(self, key: str, required: bool = True, aliases: tuple[str, ...] = ()):
        """The raw value of ``key`` (or an alias), raising a helpful error when missing."""
        self.asked.append(key)
        for k in (key, *aliases):
            if k in self.data:
                self.used.add(k)
                return self.data[k]
        if not required:
            return None
        miss = self._near_miss(key)
        hint = f" (found {miss!r}: rename it to {key!r})" if miss else ""
        raise self.error(key, f"missing required key{hint}")

    def section(self, key: str, required: bool = True, aliases: tuple[str, ...] = (),
                strict: bool | None = None):
        """The sub-object ``key`` as a :class:`Section`, or None when optional and absent.

        ``strict`` defaults to this section's; leniency is always inherited.
        """
        value = self.raw(key, required, aliases)
        if value is None:
            return None
        return self.child(value, self.field(key), strict)

    def child(self, data, path: str, strict: bool | None = None) -> Section:
        """A :class:`Section` over ``data`` (e.g. a list item) inheriting this one's rules."""
        return Section(data, path, self.source,
                       strict=self.strict if strict is None else strict, lenient=self.lenient)

    def number(
        self,
        key: str,
        default=None,
        *,
        required: bool = False,
        unit: str = "",
        positive: bool = False,
        minimum: float | None = None,
        integer: bool = False,
        aliases: tuple[str, ...] = (),
    ):
        """A finite number, checked against the given bounds."""
        value = self.raw(key, required, aliases)
        if value is None:
            return default
        what = "a whole number" if integer else "a number"
        unit_txt = f" ({unit})" if unit else ""
        if not _is_number(value) or not math.isfinite(value):
            raise self.error(key, f"must be {what}{unit_txt}, got {_show(value)}")
        if integer and value != int(value):
            raise self.error(key, f"must be {what}, got {value}")
        if positive and value <= 0:
            raise self.error(key, f"must be > 0{unit_txt}, got {value}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be >= {minimum}{unit_txt}, got {value}")
        return int(value) if integer else float(value)

    def boolean(self, key: str, default: bool) -> bool:
        """A JSON true/false."""
        value = self.raw(key, required=False)
        if value is None:
            return default
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false, got {_show(value)}")
        return value

    def choice(self, key: str, choices, default=None, *, required: bool = False, hints=None,
               ignore_case: bool = False):
        """A string among ``choices``; ``hints`` maps known wrong values to advice.

        ``ignore_case``: ``"DART"`` is read as ``"dart"`` (the canonical spelling in
        ``choices`` is returned), as SCUS reads its sampler names.
        """
        value = self.raw(key, required)
        if value is None:
            return default
        allowed = ", ".join(f'"{c}"' for c in choices)
        if not isinstance(value, str):
            raise self.error(key, f"must be one of {allowed}, got {_show(value)}")
        if value in choices:
            return value
        lower = {c.lower(): c for c in choices}
        if ignore_case and value.lower() in lower:
            return lower[value.lower()]
        extra = (hints or {}).get(value, "")
        if value.lower() in lower:
            extra = f' (did you mean "{lower[value.lower()]}"? names are case sensitive)'
        raise self.error(key, f"{value!r} is not allowed{extra}; use one of {allowed}")

    def string(self, key: str, default: str) -> str:
        """A non-empty string."""
        value = self.raw(key, required=False)
        if value is None:
            return default
        if not isinstance(value, str) or not value:
            raise self.error(key, f"must be a non-empty string, got {_show(value)}")
        return value

    def vector(self, key: str, names=("x", "y", "z"), *, required=True, unit="mm", positive=False):
        """An object of numbers ``{"x":..., "y":..., "z":...}`` as a tuple."""
        sec = self.section(key, required)
        if sec is None:
            return None
        out = tuple(sec.number(n, required=True, unit=unit, positive=positive) for n in names)
        sec.warn_unknown()
        return out

    def warn_unknown(self) -> None:
        """Check the keys that were never read (likely typos), naming the closest known key.

        An unknown key is a :class:`SceneError` when the section is strict or the key
        is close to a known one (``Youngs`` -> ``E`` is not close, but GeomObj is
        strict; ``Indentaton`` -> ``Indentation`` is close); otherwise, and always
        when the scene is lenient, a :class:`SceneWarning`.
        """
        for k in self.data:
            if k in self.used or k.startswith("_"):
                continue
            known = list(dict.fromkeys(self.asked))
            best = closest_key(k, known)
            close = [best] if best else []
            if (self.strict or close) and not self.lenient:
                if close:
                    fix = f"did you mean {close[0]!r}?"
                else:
                    near = _close_matches(k, known, n=1, cutoff=0.0)
                    fix = f"closest known key {near[0]!r}" if near else "no keys are known here"
                allowed = ", ".join(known)
                raise self.error(
                    k,
                    f"unknown key, {fix} (known here: {allowed}); fix it, prefix it with "
                    '"_" to make it a comment, or set "Lenient": true (or --lenient) to '
                    "ignore unknown keys",
                )
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            warnings.warn(
                f"{self.source}: {self.field(k)}: unknown key, ignored{hint}",
                SceneWarning,
                stacklevel=2,
            )


def _show(value) -> str:
    text = repr(value)
    return text if len(text) < 40 else text[:37] + "..."
