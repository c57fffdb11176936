"""Parsing a scene: TOML file or dict -> validated (numeric params, static structure), driven by
:data:`beamjax.scene.schema.SCHEMA`."""

from __future__ import annotations

import os
import tomllib
from typing import Any, Mapping

from . import checks
from .checks import Context, SceneError, choices_text, quote, type_name
from .schema import SCHEMA, TOP, Key, Table

__all__ = ["parse", "read", "top_keys"]


def top_keys() -> tuple:
    """The valid top-level keys, in schema order."""
    return tuple(k.name for k in TOP.keys) + tuple(t.name for t in SCHEMA)


def _join(path: str, key) -> str:
    return f"{path}.{key}" if path else str(key)


def _kinds_text(kinds) -> str:
    return f"a {quote(kinds[0])} joint" if len(kinds) == 1 else f"{choices_text(kinds)} joints"


def _keys(path: str, tab, valid, table: Table, variant) -> None:
    """Refuse keys that are not in ``valid``."""
    for key in tab:
        if key in valid:
            continue
        other = table.all_keys().get(key) if table.variants else None
        if other is not None and (other.refused or table.refuse):
            kinds = [v.name for v in table.variants if any(k.name == key for k in v.keys)]
            text = (other.refused or table.refuse).replace("{kinds}", _kinds_text(kinds))
            text = text.replace("{kind_q}", quote(variant)).replace("{kind}", variant)
            raise SceneError(f"{_join(path, key)}: {text.replace('{key}', key)}")
        where = f"in [{path}]" if path else "at the top level"
        raise SceneError(f"{_join(path, key)}: unknown key {quote(key)} {where}; valid keys are: "
                         f"{', '.join(valid)}")


def entry(path: str, tab, table: Table, ctx: Context) -> tuple[dict, dict]:
    """Check one entry of ``table`` (e.g. one ``[sections.<name>]``); return (params, structure)."""
    if not isinstance(tab, Mapping):
        raise SceneError(f"{path or 'scene'}: expected a table, got {type_name(tab)}")
    variant = None
    struct: dict[str, Any] = {}
    if table.variants:
        if table.tag in tab:
            variant = checks.choice(f"{path}.{table.tag}", tab[table.tag], table.choices)
        elif table.tag_default is not None:
            variant = table.tag_default
        else:
            raise SceneError(f"{path}.{table.tag}: missing required value; choose one of "
                             f"{choices_text(table.choices)}")
        struct[table.tag] = variant
    keys: tuple[Key, ...] = table.keys_of(variant)
    _keys(path, tab, [k.name for k in keys], table, variant)
    for name in table.required_of(variant):
        if name not in tab:
            needs = next(k.needs for k in keys if k.name == name)
            why = f" ({needs.replace('{kind}', variant or '')})" if needs else ""
            raise SceneError(f"{path}.{name}: missing required value{why}")
    params: dict[str, Any] = {}
    values: dict[str, Any] = {}
    for key in keys:
        if key.name not in tab or key.name == table.tag:
            continue
        kp = f"{path}.{key.name}"
        if key.type == "table":
            p, s = entry(kp, tab[key.name], key.table, ctx)
            values[key.name] = {**s, **p}
            if any(k.numeric for k in key.table.keys):
                params[key.name] = p
            if any(not k.numeric for k in key.table.keys):
                struct[key.name] = s
            continue
        v = checks.check_value(kp, tab[key.name], key, ctx, values)
        values[key.name] = v
        (params if key.numeric else struct)[key.name] = v
    checks.check_entry_relations(table.name, path, variant, values, params, struct, ctx)
    return params, struct


def _named_tables(key: str, data: Mapping) -> Mapping:
    """``[key.<name>]`` tables: a table of tables."""
    v = data.get(key, {})
    if not isinstance(v, Mapping):
        raise SceneError(f"{key}: expected tables [{key}.<name>], got {type_name(v)}")
    for name, tab in v.items():
        if not isinstance(tab, Mapping):
            raise SceneError(f"{key}.{name}: expected a table, got {type_name(tab)}")
    return v


def _list_of_tables(key: str, data: Mapping) -> list:
    v = data.get(key, [])
    if not isinstance(v, list) or not all(isinstance(t, Mapping) for t in v):
        raise SceneError(f"{key}: expected a list of tables ([[{key}]]), got {type_name(v)}")
    return v


def parse(data: Mapping) -> tuple[dict, dict]:
    """Validate a scene dict; return (numeric params as NumPy arrays, static structure).

    Besides every key, the size of the model is checked (:func:`beamjax.scene.checks.check_size`):
    ``modes`` above the free degrees of freedom and an estimated memory above the machine's are
    refused here, before anything is built or compiled.

    ``params[table]`` is a dict for every table but ``output``: named entries by name, list entries
    by their index as a string. ``structure[table]`` is a dict (named tables), a list (list tables),
    a dict (``analysis``, ``output``) or whether the table is given (``gravity``).
    """
    if not isinstance(data, Mapping):
        raise SceneError(f"scene: expected a table, got {type_name(data)}")
    _keys("", data, top_keys(), TOP, None)
    params: dict[str, Any] = {t.name: {} for t in SCHEMA if t.name != "output"}
    struct: dict[str, Any] = {}
    for key in TOP.keys:  # title, units
        if key.name in data:
            struct[key.name] = checks.check_value(key.name, data[key.name], key, None, {})
    ctx = Context(struct)
    for table in SCHEMA:
        name = table.name
        if table.form == "named":
            struct[name] = {}
            for entry_name, tab in _named_tables(name, data).items():
                p, s = entry(f"{name}.{entry_name}", tab, table, ctx)
                params[name][entry_name], struct[name][entry_name] = p, s
        elif table.form == "list":
            struct[name] = []
            tabs = _list_of_tables(name, data)
            if name == "beams" and not tabs:
                raise SceneError("beams: a scene needs at least one [[beams]] entry")
            for i, tab in enumerate(tabs):
                p, s = entry(f"{name}.{i}", tab, table, ctx)
                params[name][str(i)] = p
                struct[name].append(s)
        elif name == "gravity":  # structure: only whether it is given
            if name in data:
                params[name] = entry(name, data[name], table, ctx)[0]
            struct[name] = name in data
        else:
            p, s = entry(name, data.get(name, {}), table, ctx)
            if name in params:
                params[name] = p
            struct[name] = s
    checks.check_failure_output(struct, params)
    a = struct["analysis"]
    if a["kind"] == "dynamic":
        checks.check_time_step(a["t_end"], float(params["analysis"]["dt"]), struct["output"].get("every", 1))
    checks.check_size(struct, params)  # modes against the free dofs, memory against the machine's
    return params, struct


def read(source) -> Mapping:
    """The scene dict of ``source``: a path to a TOML file (str or os.PathLike) or a mapping."""
    if isinstance(source, (str, os.PathLike)):
        try:
            with open(source, "rb") as f:
                return tomllib.load(f)
        except FileNotFoundError:
            raise SceneError(f"{os.fspath(source)}: no such scene file") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
            raise SceneError(f"{os.fspath(source)}: not valid TOML: {e}") from None
        except OSError as e:  # a folder, no permission, ...
            raise SceneError(f"{os.fspath(source)}: cannot read the scene file ({e.strerror or e})") from None
    if isinstance(source, Mapping):
        return source
    raise SceneError(f"scene: expected a path to a TOML file or a dict, got {type(source).__name__}")
