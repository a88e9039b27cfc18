"""What the commands return, as typed records: the written contract of each result's fields (with units),
read by the command line's printers and by notebooks (`result.candidates[0].effect`).

Each record is read from the dict the library writes to disk (`from_json`) and gives it back unchanged
(`to_json`: what `--json` prints and what STUDY/diagnosis/*.json hold). A key a record does not declare
is kept in `extra` and given back too, so a newer writer never loses a field to an older reader; the tests
check that the results they make leave `extra` empty, so a field added without being declared is noticed.
Records also read as mappings (`result["totals"]`), as the dicts did.
"""
from __future__ import annotations

import types
import typing
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, ClassVar

import pandas as pd


def _optional(**kw):
    """A field the writer leaves out when it has nothing to say (given back only when read)."""
    return field(default=None, metadata={"optional": True, **kw})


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
        hints = typing.get_type_hints(cls)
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

    def to_json(self) -> dict:
        out = {}
        for key, f in self._keys().items():
            value = getattr(self, f.name)
            if value is None and f.metadata.get("optional"):
                continue
            out[key] = _dump(value)
        return {**out, **self.extra}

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
        return self.to_json()[key]

    def __iter__(self):
        return iter(self.to_json())

    def __len__(self) -> int:
        return len(self.to_json())

    def __repr__(self) -> str:
        keys = list(self.to_json())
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


@dataclass(frozen=True, repr=False)
class Result(Record):
    """A result whose fields are the method's own (a calibration summary: each method writes its own)."""
    kind: str = ""
    data: dict = field(default_factory=dict)
    rows_key: str | None = None
    columns: tuple[str, ...] = ()

    @classmethod
    def of(cls, kind: str, data: dict, rows: str | None = None, columns: tuple[str, ...] = ()) -> "Result":
        return cls(kind, dict(data), rows, columns)

    def to_json(self) -> dict:
        return self.data

    def to_pandas(self) -> pd.DataFrame:
        rows = self.data.get(self.rows_key, []) if self.rows_key else [self.data]
        if isinstance(rows, Mapping):
            rows = [{"name": name, **(value if isinstance(value, Mapping) else {"value": value})}
                    for name, value in rows.items()]
        frame = pd.DataFrame(rows)
        keep = [c for c in self.columns if c in frame.columns]
        return frame[keep] if keep else frame

    def __repr__(self) -> str:
        keys = list(self.data)
        return f"<demcal {self.kind}: {', '.join(keys[:8])}{', …' if len(keys) > 8 else ''}>"


@dataclass(frozen=True, repr=False)
class RunCount(Record):
    runs: int  # solver runs asked for (stored copies included)
    started: int  # of which started now
    failed: int


# --- compare ------------------------------------------------------------------------------------------

@dataclass(frozen=True, repr=False)
class ComparedElement(Record):
    element: str  # "test.observable" (a curve region: "test.observable[region]")
    test: str
    observable: str
    region: str | None
    unit: str
    measured: float
    measured_std: float
    simulated: float  # mean over the seeds
    simulated_std: float  # seed scatter pooled over the store (evaluation/scatter.py)
    simulated_std_here: float  # this point's own seeds alone
    simulated_std_dof: int
    replicates: int
    residual: float  # simulated - measured, in unit
    relative_error: float
    z: float  # residual / sqrt(measured_std^2 + simulated_std^2)
    std_assumed: bool  # a curve without a std: 5 % of its peak


@dataclass(frozen=True, repr=False)
class Totals(Record):
    elements: int
    chi2: float  # sum of z^2
    weighted_error: float  # sqrt(chi2 / elements)
    max_abs_z: float


@dataclass(frozen=True, repr=False)
class CurveFit(Record):
    test: str
    observable: str
    rmse: float | None  # in the curve's y unit
    rmse_relative_to_peak: float | None
    worst_region: str | None
    worst_region_z: float | None
    std_assumed: bool


@dataclass(frozen=True, repr=False)
class Trend(Record):
    geometry: str
    condition: str
    conditions: list[str]  # the conditions that change together
    observable: str
    points: list[dict]  # per test: test, the condition's value (keyed by its name), residual, z
    residual_change: float  # in unit, first to last
    residual_change_sd: float
    unit: str
    z_change: float
    trend: bool  # the change exceeds 2 of its sd
    text: str


@dataclass(frozen=True, repr=False)
class Failing(Record):
    element: str
    z: float
    relative_error: float
    conditions: dict  # the conditions in which this test differs from its siblings


@dataclass(frozen=True, repr=False)
class Comparison(Record):
    KIND: ClassVar[str] = "comparison"
    ROWS: ClassVar[str] = "elements"
    COLUMNS: ClassVar[tuple[str, ...]] = ("element", "unit", "measured", "measured_std", "simulated",
                                          "simulated_std", "z")
    study: str
    effects: list[str]
    parameters: dict[str, float]  # the point compared
    parameters_from: str
    calibrated: list[str]
    seeds: list[int]
    elements: list[ComparedElement]
    totals: Totals
    curves: list[CurveFit]
    trends: list[Trend]
    where_it_fails: list[Failing]  # |z| > 2, worst first
    failures: list[str]
    runs: RunCount
    run_keys: dict
    notes: list[str]


# --- diagnose -----------------------------------------------------------------------------------------

@dataclass(frozen=True, repr=False)
class CandidateTrend(Record):
    condition: str
    observable: str
    unit: str
    from_: float = field(metadata={"json": "from"})
    to: float
    seen: float  # the residual's change over the condition, in unit
    seen_sd: float
    significant: bool
    produced: float  # the change the candidate's probes produce, in unit
    produced_sd: float
    matches: bool


@dataclass(frozen=True, repr=False)
class Hypothesis(Record):
    """A refit (the baseline's or a candidate's): its chi2 measured with real runs at its best point."""
    chi2_after: float
    error_after: float  # sqrt(chi2_after / elements)
    max_abs_z_after: float
    z_after: dict[str, float]
    recalibrated: dict[str, float]  # the calibrated parameters at the best point
    rounds: list[dict]
    parameters_added: int
    aic: float
    bic: float
    runs: dict[str, int]  # by step: probes and refit (a candidate), sensitivities and refit (the baseline)


@dataclass(frozen=True, repr=False)
class Baseline(Hypothesis):
    chi2_now: float
    chi2_best: float
    improvement: float
    noise_threshold: float
    converged: bool  # the refit lowered chi2 by no more than noise: the calibration was at a local optimum
    within_tolerance: bool  # every element within 3 sd after the refit
    chi2_bar: float  # the 99 % point of chi-square for the elements' degrees of freedom


@dataclass(frozen=True, repr=False)
class Candidate(Hypothesis):
    effect: str
    physics: str
    magnitude: dict[str, float]  # 0 = off, 1 = the top of the default range
    parameters: dict[str, float]  # the effect's parameters at that magnitude, in their units
    fraction_explained: float
    chi2_reduction: float
    noise_threshold: float
    chi2_noise_sd: float
    chi2_own_noise_sd: float
    beyond_noise: bool
    plausible: bool
    within_noise_after: bool
    matches_trends: bool
    trends: list[CandidateTrend]
    reveals_measured: list[str]  # the elements its probes move
    not_run_on: list[str]
    probe: dict
    fixes: list[str]  # failing elements within 2 sd after its refit


@dataclass(frozen=True, repr=False)
class Tie(Record):
    effects: list[str]  # [first, other]
    aic_gap: float
    chi2_gap: float
    largest_z_difference: list
    moved_by_one_only: list[str]
    separating: list[list[str]]  # (geometry, why)
    separating_tests: list[str]
    separating_used: list[bool]  # the study already has that geometry
    predicted_difference: dict | None = _optional()


@dataclass(frozen=True, repr=False)
class Diagnosis(Record):
    KIND: ClassVar[str] = "diagnosis"
    ROWS: ClassVar[str] = "candidates"
    COLUMNS: ClassVar[tuple[str, ...]] = ("effect", "error_after", "chi2_after", "aic", "fraction_explained",
                                          "beyond_noise", "matches_trends", "fixes")
    study: str
    effects: list[str]
    elements: list[str]
    z_now: dict[str, float]
    simulation_std: dict[str, float]
    sigma: dict[str, float]
    chi2_now: float
    chi2_recalibrated: float
    weighted_error_now: float
    dof: int
    within_noise: bool
    failing: list[str]
    baseline: Baseline
    candidates: list[Candidate]  # best first
    indistinguishable: list[Tie]
    verdict_kind: str  # missing | indistinguishable | nothing | outside
    verdict: str
    calibrated_sensitivity_t: dict[str, dict[str, float]]
    parameters: dict[str, float]
    parameters_from: str
    seeds: list[int]
    refit_seeds: list[int]
    confirm_seeds: list[int]
    refused: dict[str, str]  # effects not tried, and why
    failures: list[str]
    runs: RunCount


# --- versions -----------------------------------------------------------------------------------------

@dataclass(frozen=True, repr=False)
class EffectChange(Record):
    KIND: ClassVar[str] = "new version"
    ROWS: ClassVar[str] = "parameters"
    effect: str
    version: int
    archived: str
    parameters: dict[str, dict]  # the effect's parameters as written: low, high, start
    starts: dict[str, dict]  # calibrated parameters that start elsewhere: start, from


@dataclass(frozen=True, repr=False)
class Version(Record):
    version: int
    effects: list[str]
    calibrated: bool
    calibrated_parameters: int
    elements: int
    chi2: float
    weighted_error: float
    max_abs_z: float
    aic: float
    bic: float
    z: dict[str, float]
    calibration_runs: int
    compare_runs: int
    diagnosis_runs: int


@dataclass(frozen=True, repr=False)
class Ladder(Record):
    KIND: ClassVar[str] = "ladder"
    ROWS: ClassVar[str] = "versions"
    COLUMNS: ClassVar[tuple[str, ...]] = ("version", "effects", "weighted_error", "max_abs_z", "aic", "bic",
                                          "calibrated")
    study: str
    versions: list[Version]


# --- uncertainty --------------------------------------------------------------------------------------

@dataclass(frozen=True, repr=False)
class ParameterUncertainty(Record):
    value: float
    std: float  # in the parameter's unit (inf along a direction the tests do not see)
    coded_std: float
    identified: bool
    why: str


@dataclass(frozen=True, repr=False)
class Uncertainty(Record):
    KIND: ClassVar[str] = "uncertainty"
    ROWS: ClassVar[str] = "parameters"
    study: str
    parameters_from: str
    parameters: dict[str, ParameterUncertainty]
    correlation: dict[str, dict[str, float]]
    singular_values: list[float]
    runs: RunCount


# --- report -------------------------------------------------------------------------------------------

@dataclass(frozen=True, repr=False)
class Report(Record):
    KIND: ClassVar[str] = "report"
    ROWS: ClassVar[str] = "figures"
    report: str  # the page (self-contained HTML)
    figures: list[str]
    tables: list[str]  # each as CSV and Markdown beside the page
    vtk: list[str]
    solver_runs: int  # started for the report
    notes: list[str]
