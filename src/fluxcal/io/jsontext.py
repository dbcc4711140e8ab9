"""Indented JSON text of a large document, the exact bytes of :func:`fluxcal.io.write_json` in a fraction of the time.

``json.dumps(..., indent=2)`` runs the standard library's pure-Python generator encoder (the C
encoder is used only without ``indent``), and :func:`fluxcal.io.atomic._jsonable` first copies the
whole tree to turn numpy scalars and non-finite floats into plain values.  For ALIGNMENT.json of
10,000 events (half a million values) the two take about a second.  :func:`dumps_indented` does
both in one recursive pass that appends to a list, with the same rules:

- dicts keep their order, keys become ``str(key)``, an empty one is ``{}``;
- lists, tuples and ndarrays (``tolist()``) are arrays, an empty one is ``[]``;
- strings are escaped by the standard library's ``encode_basestring_ascii`` (``ensure_ascii``);
- ``bool``/``numpy.bool_`` are ``true``/``false``, ``None`` is ``null``, integers (numpy too) are
  ``int.__repr__``, floats (numpy too) are ``float.__repr__`` of ``float(x)`` and ``null`` when not finite;
- anything else raises ``TypeError`` as ``json.dumps`` does.
"""

from __future__ import annotations

import math
from json.encoder import encode_basestring_ascii
from typing import Any

__all__ = ["dumps_indented"]


def dumps_indented(obj: Any, indent: int = 2) -> str:
    """``json.dumps(_jsonable(obj), indent=indent) + "\\n"``, byte for byte (see the module docstring).

    Parameters
    ----------
    obj : dict, list or scalar
        The document (plain Python values, numpy scalars and arrays allowed).
    indent : int
        Spaces per nesting level.

    Raises
    ------
    TypeError
        A value JSON cannot represent.
    RecursionError
        A circular reference, or nesting deeper than the interpreter's recursion limit.
    """
    import numpy as np

    parts: list[str] = []
    add = parts.append
    frepr = float.__repr__
    irepr = int.__repr__
    isfinite = math.isfinite
    esc = encode_basestring_ascii
    np_floating, np_integer, np_bool, ndarray = np.floating, np.integer, np.bool_, np.ndarray
    pads = ["\n"]
    keys: dict[str, str] = {}  # escaped "key": of the str keys seen

    def pad(level: int) -> str:
        while len(pads) <= level:
            pads.append("\n" + " " * (indent * len(pads)))
        return pads[level]

    def scalar(o: Any) -> str | None:
        t = type(o)
        if t is float:
            return frepr(o) if isfinite(o) else "null"
        if t is str:
            return esc(o)
        if o is None:
            return "null"
        if o is True:
            return "true"
        if o is False:
            return "false"
        if t is int:
            return irepr(o)
        if isinstance(o, (dict, list, tuple, ndarray)):
            return None
        if isinstance(o, np_bool):
            return "true" if o else "false"
        if isinstance(o, (float, np_floating)):
            f = float(o)
            return frepr(f) if isfinite(f) else "null"
        if isinstance(o, np_integer):
            return irepr(int(o))
        if isinstance(o, str):
            return esc(o)
        if isinstance(o, int):
            return irepr(o)
        raise TypeError(f"Object of type {type(o).__name__} is not JSON serializable")

    def enc(o: Any, level: int) -> None:
        t = type(o)
        if not (t is dict or t is list or t is tuple):
            if isinstance(o, ndarray):
                enc(o.tolist(), level)
                return
            s = scalar(o)
            if s is not None:
                add(s)
                return
        if isinstance(o, dict):
            if not o:
                add("{}")
                return
            inner = pad(level + 1)
            sep = "{" + inner
            for k, v in o.items():
                key = keys.get(k) if type(k) is str else None
                if key is None:
                    key = keys[k] = esc(str(k)) + ": "
                t = type(v)
                if t is float and isfinite(v):     # the common leaves inline, the rest through enc
                    add(sep + key + frepr(v))
                elif t is str:
                    add(sep + key + esc(v))
                elif t is int:
                    add(sep + key + irepr(v))
                elif v is None:
                    add(sep + key + "null")
                else:
                    add(sep + key)
                    enc(v, level + 1)
                sep = "," + inner
            add(pad(level) + "}")
            return
        if not o:
            add("[]")
            return
        inner = pad(level + 1)
        if all(type(v) is float for v in o) and all(isfinite(v) for v in o):
            add("[" + inner + ("," + inner).join(map(frepr, o)) + pad(level) + "]")
            return
        first = True
        for v in o:
            add("[" + inner if first else "," + inner)
            first = False
            enc(v, level + 1)
        add(pad(level) + "]")

    enc(obj, 0)
    add("\n")
    return "".join(parts)
