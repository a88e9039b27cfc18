"""A result as a typed record: declared fields read from the JSON a writer made (`from_json`) and given
back unchanged (`to_json`). A key the record does not declare is kept in `extra` and given back too, so a
newer writer never loses a field to an older reader; `undeclared()` lists such keys, so a test notices a
field added without being declared. Records also read as mappings by JSON key (`result["totals"]`).
Subclasses are frozen dataclasses (`@dataclass(frozen=True, repr=False)`); a field may carry a JSON name
(`field(metadata={"json": "from"})`) and nest records, lists and dicts of records.
"""
from __future__ import annotations

import functools
import types
import typing
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, ClassVar

import pandas as pd


def optional_field(**metadata):
    """A field the writer leaves out when it has nothing to say (given back only when it was read)."""
    return field(default=None, kw_only=True, metadata={"optional": True, **metadata})


def _convert(tp, value):
    if value is None:
        return None
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        (inner,) = [a for a in args if a is not type(None)] or (Any,)
        return _convert(inner, value)
    if isinstance(tp, type) and issubclass(tp, Record) and isinstance(value, Mapping):
        return tp.from_json(value)
    if origin is list and args and isinstance(value, list):
        return [_convert(args[0], v) for v in value]
    if origin is dict and len(args) == 2 and isinstance(value, Mapping):
        return {k: _convert(args[1], v) for k, v in value.items()}
    return value


def _dump(value):
    if isinstance(value, Record):
        return value.to_json()
    if isinstance(value, list):
        return [_dump(v) for v in value]
    if isinstance(value, dict):
        return {k: _dump(v) for k, v in value.items()}
    return value


@functools.cache
def _hints(cls) -> dict[str, Any]:
    """A record class's field types, resolved once (from_json runs per nested record)."""
    return typing.get_type_hints(cls)


@dataclass(frozen=True, repr=False)
class Record(Mapping):
    """A result record: typed fields, `from_json` / `to_json`, and read-only mapping access by JSON key."""
    KIND: ClassVar[str] = ""
    ROWS: ClassVar[str | None] = None  # the field that to_pandas() tabulates (the record itself when None)
    COLUMNS: ClassVar[tuple[str, ...]] = ()  # the columns worth a first look (all when empty)
    extra: dict = field(default_factory=dict, kw_only=True, repr=False)  # keys not declared (module text)

    @classmethod
    def _keys(cls) -> dict[str, Any]:
        return {f.metadata.get("json", f.name): f for f in fields(cls) if f.name != "extra"}

    @classmethod
    def from_json(cls, data: Mapping):
        hints = _hints(cls)
        keys = cls._keys()
        values, missing = {}, []
        for key, f in keys.items():
            if key in data:
                values[f.name] = _convert(hints[f.name], data[key])
            elif f.default is MISSING and f.default_factory is MISSING:
                missing.append(key)
        if missing:
            raise ValueError(f"{cls.__name__}: the result lacks {', '.join(missing)}")
        return cls(**values, extra={k: v for k, v in data.items() if k not in keys})

    def _present(self) -> dict[str, Any]:
        """The declared fields the record gives back (an optional one only when it was read), by JSON key."""
        return {key: f for key, f in self._keys().items()
                if not (f.metadata.get("optional") and getattr(self, f.name) is None)}

    def to_json(self) -> dict:
        return {**{key: _dump(getattr(self, f.name)) for key, f in self._present().items()}, **self.extra}

    def undeclared(self) -> list[str]:
        """Every key, here or in a nested record, that its record does not declare ("path.key")."""
        out = [k for k in self.extra]
        for f in fields(self):
            value = getattr(self, f.name)
            items = (value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list)
                     else [(None, value)])
            for k, v in items:
                if isinstance(v, Record):
                    out += [f"{f.name}{'' if k is None else f'[{k}]'}.{u}" for u in v.undeclared()]
        return out

    def __getitem__(self, key: str) -> Any:
        present = self._present()
        if key in present:  # only this field is turned into JSON, not the whole record
            return _dump(getattr(self, present[key].name))
        return self.extra[key]

    def __iter__(self):
        return iter([*self._present(), *self.extra])

    def __len__(self) -> int:
        return len(self._present()) + len(self.extra)

    def __repr__(self) -> str:
        keys = list(self)
        return f"<demcal {self.KIND or type(self).__name__}: {', '.join(keys[:8])}{', …' if len(keys) > 8 else ''}>"

    def to_pandas(self) -> pd.DataFrame:
        data = self.to_json()
        rows = data.get(self.ROWS, []) if self.ROWS else [data]
        if isinstance(rows, Mapping):  # {name: record}: one row per name
            rows = [{"name": name, **(value if isinstance(value, Mapping) else {"value": value})}
                    for name, value in rows.items()]
        frame = pd.DataFrame(rows)
        keep = [c for c in self.COLUMNS if c in frame.columns]
        return frame[keep] if keep else frame
