"""Declarative plugin parameters: one table per plugin, parsed and validated at load.

Every mi_gems plugin describes its parameters once, as a list of :class:`Param`;
:func:`parse_props` reads a ``mi.Properties`` (from XML or ``mi.load_dict``) against
that table and returns plain Python values.  Any problem raises :class:`ParamError`
whose message is one line naming the plugin, the parameter and the accepted range,
e.g. ``marschner: parameter 'eta' = 0.5 is out of range [1, 3]``.

:func:`param_table` renders the same table as the rst ``pluginparameters`` block used
in module docstrings, so the documentation cannot drift from the code.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

__all__ = ["Param", "ParamError", "parse_props", "param_table", "check_range"]


class ParamError(ValueError):
    """A bad plugin parameter.  ``str(err)`` is a single line: plugin, parameter, range."""

    def __init__(self, plugin: str, name: str, message: str):
        self.plugin, self.name = plugin, name
        super().__init__(f"{plugin}: parameter '{name}' {message}")


# Type tags -------------------------------------------------------------------
# float, int, bool, str        : Python scalars
# "rgb"                        : 3-tuple of floats (XML <rgb>, <spectrum value="x">, a number, a list)
# "transform"                  : mi.ScalarTransform4f (XML <transform>)
# "object"                     : a nested Mitsuba object (emitter, integrator, ...); see Param.object_kind
_TYPE_NAMES = {float: "float", int: "integer", bool: "boolean", str: "string",
               "rgb": "rgb", "transform": "transform", "object": "object"}


@dataclass
class Param:
    name: str
    type: Any
    default: Any = None
    doc: str = ""
    range: tuple | None = None          # inclusive (lo, hi); None on a side means unbounded
    choices: Sequence[str] | None = None
    required: bool = False
    check: Callable[[Any], str | None] | None = None   # returns an error text or None
    traversable: bool = False           # exposed through traverse() by the plugin
    aliases: Sequence[str] = field(default_factory=tuple)

    def type_name(self) -> str:
        return _TYPE_NAMES.get(self.type, str(self.type))

    def accepted(self) -> str:
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.range is not None:
            lo, hi = self.range
            lo_s = "-inf" if lo is None else _fmt(lo)
            hi_s = "inf" if hi is None else _fmt(hi)
            return f"[{lo_s}, {hi_s}]"
        return f"a {self.type_name()}"


def _fmt(x) -> str:
    if isinstance(x, float) and x.is_integer():
        return str(int(x))
    return f"{x:g}" if isinstance(x, float) else str(x)


def check_range(plugin: str, name: str, value, lo=None, hi=None):
    """Raise ParamError unless lo <= value <= hi (componentwise for sequences)."""
    vals = value if isinstance(value, (tuple, list)) else (value,)
    for v in vals:
        if not math.isfinite(v) or (lo is not None and v < lo) or (hi is not None and v > hi):
            lo_s = "-inf" if lo is None else _fmt(lo)
            hi_s = "inf" if hi is None else _fmt(hi)
            raise ParamError(plugin, name, f"= {_show(value)} is out of range [{lo_s}, {hi_s}]")


def _show(v) -> str:
    if isinstance(v, (tuple, list)):
        return "(" + ", ".join(_fmt(float(x)) for x in v) + ")"
    if isinstance(v, float):
        return _fmt(v)
    return repr(v)


def _to_rgb(v) -> tuple[float, float, float] | None:
    """Convert what Mitsuba hands over for a colour to an rgb tuple (None if impossible)."""
    if isinstance(v, bool):
        return None
    if isinstance(v, (int, float)):
        return (float(v),) * 3
    # mi.ScalarColor3d, Array3f64, lists, tuples
    try:
        vals = [float(v[i]) for i in range(len(v))]
    except Exception:
        vals = None
    if vals is not None:
        if len(vals) == 1:
            return (vals[0],) * 3
        if len(vals) == 3:
            return tuple(vals)  # type: ignore[return-value]
        return None
    # a constant texture / spectrum object: evaluate its mean
    try:
        import mitsuba as mi
        if isinstance(v, mi.Texture):
            m = v.mean()
            m = float(m[0]) if hasattr(m, "__len__") else float(m)
            params = mi.traverse(v)
            for key in params.keys():
                if key.endswith("value"):
                    val = params[key]
                    try:
                        arr = [float(val[i][0]) if hasattr(val[i], "__len__") else float(val[i])
                               for i in range(len(val))]
                    except Exception:
                        arr = [float(val)] * 3
                    if len(arr) == 1:
                        arr = arr * 3
                    if len(arr) == 3:
                        return tuple(arr)  # type: ignore[return-value]
            return (m, m, m)
    except Exception:
        pass
    return None


def _convert(plugin: str, p: Param, raw):
    t = p.type
    if t is bool:
        if isinstance(raw, bool):
            return raw
        if isinstance(raw, str) and raw.lower() in ("true", "false"):
            return raw.lower() == "true"
        raise ParamError(plugin, p.name, f"= {raw!r} must be a boolean (true or false)")
    if t is int:
        if isinstance(raw, bool) or not isinstance(raw, (int, float)) or float(raw) != int(raw):
            raise ParamError(plugin, p.name, f"= {raw!r} must be an integer, {p.accepted()}")
        return int(raw)
    if t is float:
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            try:
                raw = float(raw[0]) if len(raw) == 1 else raw  # type: ignore[index]
            except Exception:
                pass
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            raise ParamError(plugin, p.name, f"= {raw!r} must be a float, {p.accepted()}")
        return float(raw)
    if t is str:
        if not isinstance(raw, str):
            raise ParamError(plugin, p.name, f"= {raw!r} must be a string, {p.accepted()}")
        return raw
    if t == "rgb":
        rgb = _to_rgb(raw)
        if rgb is None:
            raise ParamError(plugin, p.name, f"= {raw!r} must be an rgb colour (three floats)")
        return rgb
    if t == "transform":
        import mitsuba as mi
        if isinstance(raw, (mi.ScalarTransform4f, getattr(mi, "ScalarAffineTransform4f", mi.ScalarTransform4f))):
            return raw
        try:
            return mi.ScalarTransform4f(raw)
        except Exception:
            raise ParamError(plugin, p.name, "must be a transform") from None
    return raw  # object or custom


def parse_props(plugin: str, props, spec: Sequence[Param], *, allow_objects: bool = False,
                extra_ok: Callable[[str], bool] | None = None) -> dict[str, Any]:
    """Validate ``props`` against ``spec``; return {name: value} with defaults filled in.

    * an unknown parameter raises (``extra_ok(name)`` may whitelist names, e.g. ``to_world``);
    * nested objects (``props.objects()``) are accepted when ``allow_objects`` and returned
      under their own names unless a Param of type "object" claims them;
    * ``id`` is ignored.
    """
    by_name: dict[str, Param] = {}
    for p in spec:
        by_name[p.name] = p
        for a in p.aliases:
            by_name[a] = p
    out: dict[str, Any] = {}
    names = list(props.keys()) if hasattr(props, "keys") else list(props)
    for key in names:
        if key == "id":
            continue
        p = by_name.get(key)
        if p is None:
            raw = props[key]
            is_obj = _is_object(raw)
            if (is_obj and allow_objects) or (extra_ok is not None and extra_ok(key)):
                out[key] = raw
                continue
            known = ", ".join(sorted(q.name for q in spec)) or "none"
            raise ParamError(plugin, key, f"is unknown (accepted parameters: {known})")
        if p.name in out:
            raise ParamError(plugin, p.name, "is given twice")
        value = _convert(plugin, p, props[key])
        out[p.name] = value
    for p in spec:
        if p.name not in out:
            if p.required:
                raise ParamError(plugin, p.name, f"is required ({p.accepted()})")
            out[p.name] = p.default
            continue
        v = out[p.name]
        if p.choices is not None and p.type is str and v not in p.choices:
            raise ParamError(plugin, p.name, f"= {v!r} is not {p.accepted()}")
        if p.range is not None and p.type in (float, int, "rgb"):
            check_range(plugin, p.name, v, *p.range)
        if p.check is not None:
            msg = p.check(v)
            if msg:
                raise ParamError(plugin, p.name, msg)
    for key in names:  # tell Mitsuba we used everything (no "unreferenced property" warning)
        try:
            props.mark_queried(key)
        except Exception:
            pass
    return out


def _is_object(v) -> bool:
    try:
        import mitsuba as mi
        return isinstance(v, mi.Object) and not isinstance(v, mi.Texture)
    except Exception:
        return False


def mesh_children(props, exclude=()):
    """Split a Python ``mi.Mesh`` plugin's nested objects: ``(base, sensor)`` where ``base`` is
    the ``mi.Properties`` the base class takes (the shape's id and every nested BSDF, medium or
    emitter; not textures, not the keys in ``exclude``) and ``sensor`` the nested camera or
    ``None``."""
    import mitsuba as mi
    sensor = None
    base = mi.Properties()
    base.set_id(props.id())
    for key in props.keys():
        v = props[key]
        if isinstance(v, mi.Sensor):
            sensor = v
        elif isinstance(v, mi.Object) and not isinstance(v, mi.Texture) and key not in exclude:
            base[key] = v
    return base, sensor


def param_table(spec: Sequence[Param]) -> str:
    """The rst ``pluginparameters`` table for a docstring (name, type, default, meaning)."""
    lines = [".. pluginparameters::", ""]
    for p in spec:
        default = "required" if p.required else ("—" if p.default is None else _show(p.default))
        acc = f" Accepted: {p.accepted()}." if (p.range is not None or p.choices is not None) else ""
        lines.append(f" * - {p.name}")
        lines.append(f"   - |{p.type_name()}|")
        lines.append(f"   - {p.doc} (Default: {default}).{acc}")
        if p.traversable:
            lines.append("   - |exposed|")
        lines.append("")
    return "\n".join(lines)
