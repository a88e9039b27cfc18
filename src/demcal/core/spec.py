"""The frozen run specification, and the run key: a hash of the files the solver is handed.

The key is computed from the rendered input (deck or script and every extra file: meshes, packings)
and the solver's version, nothing else: a change to a template, a geometry's Python, a default or a
mapping changes a byte the solver reads and so the key; a study's name, its description or the order of
its tables does not. The spec is kept beside the files (spec.json) for people and for the report.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any, Mapping

KEY_LENGTH = 24  # hex characters of sha256 used as the run directory name


def _frozen(mapping: Mapping[str, Any]) -> tuple[tuple[str, Any], ...]:
    return tuple(sorted(mapping.items()))


@dataclass(frozen=True)
class RunSpec:
    """Everything that decides a solver run's outcome. Changing anything gives a new key."""

    solver: str
    geometry: str
    contact_law: str
    effects: tuple[str, ...]
    material: tuple[tuple[str, Any], ...]
    wall: tuple[tuple[str, Any], ...]
    parameters: tuple[tuple[str, Any], ...]
    conditions: tuple[tuple[str, Any], ...]
    seed: int

    @classmethod
    def make(cls, *, solver: str, geometry: str, contact_law: str,
             effects, material: Mapping, wall: Mapping, parameters: Mapping, conditions: Mapping,
             seed: int) -> "RunSpec":
        return cls(solver, geometry, contact_law, tuple(sorted(effects)),
                   _frozen(material), _frozen(wall), _frozen(parameters), _frozen(conditions), int(seed))

    def to_json(self) -> dict[str, Any]:
        return {
            "solver": self.solver, "geometry": self.geometry,
            "contact_law": self.contact_law, "effects": list(self.effects),
            "material": dict(self.material), "wall": dict(self.wall),
            "parameters": dict(self.parameters), "conditions": dict(self.conditions), "seed": self.seed,
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> "RunSpec":
        return cls.make(**{k: data[k] for k in (
            "solver", "geometry", "contact_law", "effects", "material", "wall",
            "parameters", "conditions", "seed")})

    def canonical(self) -> str:
        return json.dumps(self.to_json(), sort_keys=True, separators=(",", ":"), allow_nan=False)

    def digest(self) -> str:
        """The spec's own hash: names a request whose input could not be rendered (it has no run key)."""
        return hashlib.sha256(self.canonical().encode()).hexdigest()[:KEY_LENGTH]

    # convenient read access
    @property
    def params(self) -> dict[str, Any]:
        return dict(self.parameters)

    @property
    def conds(self) -> dict[str, Any]:
        return dict(self.conditions)

    @property
    def mat(self) -> dict[str, Any]:
        return dict(self.material)

    @property
    def wall_mat(self) -> dict[str, Any]:
        return dict(self.wall)


def file_digest(content: str | bytes) -> str:
    return hashlib.sha256(content.encode() if isinstance(content, str) else content).hexdigest()


def run_key(files: Mapping[str, str | bytes], solver_version: str) -> str:
    """The run key: the solver's version and every input file's name and content hash, in name order."""
    digest = hashlib.sha256(solver_version.encode() + b"\0")
    for name in sorted(files):
        digest.update(name.encode() + b"\0" + file_digest(files[name]).encode() + b"\0")
    return digest.hexdigest()[:KEY_LENGTH]
