"""What the commands return, as typed records (demcal.core.record): the written contract of each result's
fields, with units, read by the command line's printers and by notebooks (`result.candidates[0].effect`).
Each reads the dict the library writes to disk and gives it back unchanged (what `--json` prints and what
STUDY/diagnosis/*.json hold). A calibration's summary is its method's own record (calibrate/method.py).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from .core.record import Record, optional_field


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
    matches: bool  # its probes do not push the seen trend further the wrong way
    after_refit: float | None = optional_field()  # the residual's change at its refitted point, in unit
    after_refit_sd: float | None = optional_field()  # its standard error (the means' at both ends)
    left_after_refit: bool | None = optional_field()  # beyond 2 of them: the refit leaves the trend
    after_refit_seed_sd: float | None = optional_field()  # the model's seeds' part of it alone
    # per parameter of the effect: how far its probes move this trend the way the measurements go, in sd
    # (a seen trend only; verdict._toward)
    toward_z: list[float] | None = optional_field()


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
    reproduces_trends: bool | None = optional_field()  # its refit leaves no trend across conditions
    trend_chi2_after: float | None = optional_field()  # sum of the trends' squared z after its refit
    trend_bar: float | None = optional_field()  # the 95 % point of chi-square, one dof per trend (None: none)
    # when it leaves the trends and another tied refit does not: do the two refits' trends differ beyond
    # their seeds' scatter (chi2, bar, differ, against)? Only then is it set apart
    trend_difference: dict | None = optional_field()
    # the direction of its signature over the seen trends, best parameter (verdict.signature_z; None: no trend
    # seen), and, when it was still tied after the trends were compared, why its signature set it apart
    signature_z: float | None = optional_field()
    signature_difference: dict | None = optional_field()
    # past every bar of "beyond noise" but the seed noise's: run again on more seeds when no candidate leads
    undecided: bool | None = optional_field()  # absent from older results
    frees: list[str] | None = optional_field()  # parameters the baseline holds at a bound, inside after its refit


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
    predicted_difference: dict | None = optional_field()


@dataclass(frozen=True, repr=False)
class Scatter(Record):
    """The laboratory's replicate scatter over the model's seeds (diagnosis/spread.py): one-sided z per
    element and their sum against the 99 % bar; shown beside the verdict, not used to judge."""
    excess: bool
    chi2: float
    bar: float | None  # None: no element could be compared
    elements: int
    z: dict[str, float]
    ratio: dict[str, float]  # laboratory's std over the model's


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
    scatter: Scatter | None = optional_field()  # absent from older results
    set_apart_by_trend: list[str] | None = optional_field()  # within noise of the answer, but leave a trend
    # the undecided candidates run again on more seeds, and those seeds (empty: none needed)
    settled: dict | None = optional_field()  # absent from older results
    # refits whose confirmed point did not hold, continued on the confirmation's seeds: hypotheses, seeds,
    # reconfirm_seeds (empty: none needed)
    continued: dict | None = optional_field()  # absent from older results
    # candidates confirmed after the baseline's confirmation came out above their refit's chi2
    confirmed_late: list[str] | None = optional_field()  # absent from older results
    held_at_bounds: dict[str, str] | None = optional_field()  # calibrated parameters at a bound: low | high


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
