"""``umsnn-mj config``: every key ``--set`` accepts, with its value, default, allowed values and unit.

Read from the config dataclasses themselves: a field's type gives its allowed values
(``Literal`` choices, booleans, numbers, pairs), its default comes from the dataclass,
and its comment (``# s, MuJoCo physics step``: the unit first, where there is one) is
the description. Nothing here is typed twice.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import json
import re
import types
import typing

from umsnn_mj.sim.config import RunConfig, _hints

_FIELD = re.compile(r"^\s+(\w+)\s*:\s*[^=#]+?(?:=\s*[^#]*?)?\s*(?:#\s*(.*))?$")


@functools.cache
def field_comments(cls) -> dict[str, str]:
    """field -> the comment on its line in the class source ("" when none)."""
    try:
        src = inspect.getsource(cls)
    except (OSError, TypeError):
        return {}
    names = {f.name for f in dataclasses.fields(cls)}
    out: dict[str, str] = {}
    for line in src.splitlines():
        m = _FIELD.match(line)
        if m and m.group(1) in names and m.group(1) not in out:
            out[m.group(1)] = (m.group(2) or "").strip()
    return out


def allowed(hint) -> str:
    """What a field of type ``hint`` accepts, in words."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(allowed(a) for a in typing.get_args(hint))
    if origin is typing.Literal:
        return " | ".join(str(a) for a in typing.get_args(hint))
    if origin is tuple:
        return f"{len(typing.get_args(hint))} numbers, comma-separated"
    if hint is bool:
        return "true | false"
    if hint is int:
        return "integer"
    if hint is float:
        return "number"
    if hint is str:
        return "text"
    if origin is dict:
        return "field=% per parameter"
    return getattr(hint, "__name__", str(hint))


def _fmt(v) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return repr(v)  # the shortest text that reads back as the same number
    if isinstance(v, (tuple, list)):
        return ",".join(_fmt(x) for x in v)
    if isinstance(v, dict):
        return json.dumps(v) if v else "{}"
    return str(v)


def _default(f: dataclasses.Field):
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    return None


def describe(cfg: RunConfig) -> list[dict]:
    """One row per ``--set`` key: key, value (resolved), default (the dataclass's), allowed,
    description (the field's comment, its unit first)."""
    rows = []
    sections = {
        "params": cfg.params,
        "controller": cfg.controller,
        "baseline": cfg.baseline,
        "reference": cfg.reference,
        "sim": cfg.sim,
        "log": cfg.log,
        "perturb": cfg.perturb,
    }
    top = _hints(RunConfig)
    comments = field_comments(RunConfig)
    for f in dataclasses.fields(RunConfig):
        if f.name in sections or f.name in ("plant", "preset", "law_params"):
            continue
        rows.append(
            {
                "key": f.name if f.name != "model_error_pct" else "model_error_pct.<field>",
                "value": _fmt(getattr(cfg, f.name)),
                "default": _fmt(_default(f)),
                "allowed": allowed(top[f.name]),
                "description": comments.get(f.name, ""),
            }
        )
    from umsnn_mj.control.registry import resolve_law

    spec = resolve_law(cfg.law)
    if spec.section == "law_params" and spec.cls.Params is not None:  # the law's own: law.<field>
        rows += _section_rows("law", spec.params(cfg))
    for name, obj in sections.items():
        rows += _section_rows(name, obj)
    return rows


def _section_rows(prefix: str, obj) -> list[dict]:
    """One row per field of the dataclass ``obj``, keyed ``<prefix>.<field>``."""
    cls = type(obj)
    hints, comments = _hints(cls), field_comments(cls)
    return [
        {
            "key": f"{prefix}.{f.name}",
            "value": _fmt(getattr(obj, f.name)),
            "default": _fmt(_default(f)),
            "allowed": allowed(hints[f.name]),
            "description": comments.get(f.name, ""),
        }
        for f in dataclasses.fields(cls)
    ]


def config_cli(*, plant: str, preset: str, overrides, as_json: bool = False) -> int:
    from umsnn_mj.sim.run import resolve_config

    cfg = resolve_config(plant, preset, overrides)
    if as_json:
        print(cfg.to_json())
        return 0
    rows = describe(cfg)
    w = {k: max(len(k), *(len(r[k]) for r in rows)) for k in ("key", "value", "default")}
    wa = min(34, max(len("allowed"), *(len(r["allowed"]) for r in rows)))
    from umsnn_mj.control.registry import resolve_law

    spec = resolve_law(cfg.law)
    where = (
        "law.<name> = the law's own parameters"
        if spec.section == "law_params"
        else f"law.<name> = {spec.section}.<name>"
    )
    print(
        f"{plant} / {preset}, law {spec.name}: every key --set takes (value: as resolved; * differs "
        f"from the field's default; {where})\n"
    )
    print(
        f"  {'key':<{w['key']}}  {'value':<{w['value']}}  {'default':<{w['default']}}  "
        f"{'allowed':<{wa}}  description (unit first)"
    )
    for r in rows:
        mark = "*" if r["value"] != r["default"] else " "
        print(
            f"{mark} {r['key']:<{w['key']}}  {r['value']:<{w['value']}}  "
            f"{r['default']:<{w['default']}}  {r['allowed']:<{wa}}  {r['description']}"
        )
    return 0
