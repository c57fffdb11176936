"""Writing a scene back: (params, structure) -> a TOML-shaped dict -> TOML text, key order and
table forms from :data:`beamjax.scene.schema.SCHEMA`."""

from __future__ import annotations

import json
import re
from typing import Any, Mapping

import jax
import numpy as np

from .checks import FrozenDict, thaw
from .schema import SCHEMA, TOP, Table

__all__ = ["scene_dict", "dumps", "toml_value", "toml_key", "differences"]


def to_python(a):
    """An array as a float or nested lists of floats."""
    a = np.asarray(a)
    return a.tolist() if a.ndim else float(a)


def _entry(table: Table, s: Mapping, p: Mapping) -> dict:
    """One entry as a dict, keys in schema order (numbers from ``p``, the rest from ``s``)."""
    out: dict[str, Any] = {}
    for key in table.keys_of(s.get(table.tag) if table.variants else None):
        if key.type == "table":
            if key.name in s or key.name in p:
                out[key.name] = _entry(key.table, s.get(key.name, {}), p.get(key.name, {}))
        elif key.name in s:
            out[key.name] = thaw(s[key.name])
        elif key.name in p:
            out[key.name] = to_python(p[key.name])
    return out


def scene_dict(structure, params) -> dict:
    """The scene as a TOML-shaped dict of Python values; empty tables left out."""
    out: dict[str, Any] = {k.name: structure[k.name] for k in TOP.keys if k.name in structure}
    for table in SCHEMA:
        name, st, pa = table.name, structure[table.name], params.get(table.name, {})
        if table.form == "named":
            out[name] = {n: _entry(table, s, pa[n]) for n, s in st.items()}
        elif table.form == "list":
            out[name] = [_entry(table, s, pa[str(i)]) for i, s in enumerate(st)]
        elif name == "gravity":
            if st:
                out[name] = _entry(table, {}, pa)
        else:
            out[name] = _entry(table, st, pa)
    return {k: v for k, v in out.items() if v != {} and v != []}


_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def toml_key(k: str) -> str:
    return k if _BARE_KEY.match(k) else json.dumps(k, ensure_ascii=False)


def toml_value(v) -> str:
    if isinstance(v, (FrozenDict, Mapping)):
        return "{ " + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, (np.ndarray, jax.Array)):
        return toml_value(to_python(np.asarray(v, dtype=float)))
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dumps(d: Mapping) -> str:
    """TOML text of a scene dict (as :func:`scene_dict` gives)."""
    lines = [f"{toml_key(k.name)} = {toml_value(d[k.name])}" for k in TOP.keys if k.name in d]
    for table in SCHEMA:
        if table.name not in d:
            continue
        if table.form == "named":
            entries = [(f"[{table.name}.{toml_key(n)}]", e) for n, e in d[table.name].items()]
        elif table.form == "list":
            entries = [(f"[[{table.name}]]", e) for e in d[table.name]]
        else:
            entries = [(f"[{table.name}]", d[table.name])]
        for header, e in entries:
            lines += ["", header] + [f"{toml_key(k)} = {toml_value(v)}" for k, v in e.items()]
    return "\n".join(lines).lstrip("\n") + "\n"


def _paths_differing(a, b, path="") -> list:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b), key=str):
            out += _paths_differing(a.get(key), b.get(key), f"{path}.{key}" if path else str(key))
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _paths_differing(x, y, f"{path}[{i}]")]
    return [] if a == b else [path]


def differences(toml_a: str, toml_b: str) -> list:
    """The key paths (``materials.steel.E``, ``loads[0].value``) where two scene TOML texts differ."""
    import tomllib

    return _paths_differing(tomllib.loads(toml_a), tomllib.loads(toml_b))
