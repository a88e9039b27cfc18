"""Assemble the report: collect what the study has done, draw the figures and renders, write the
tables (CSV + Markdown) and the page into STUDY/report/."""
from __future__ import annotations

import html
import shutil
import subprocess
from datetime import datetime, timezone
from pathlib import Path

import pandas as pd

from ..core.fileio import atomic_write, output_folder
from ..core.tables import markdown
from ..study import Study
from ..versions import ladder_row
from . import calibration_figures as cf
from . import figures as fg
from . import tables as tb
from .collect import StudyRecord, collect
from .page import Section, figure_html, page_html, table_html
from .renders import render_final_state

REPORT_DIR = "report"
OWN_SUFFIXES = (".png", ".vtp", ".csv", ".md", ".html")


def _fresh(folder: Path) -> None:
    """Empty the report folder of what an earlier report wrote (nothing else lives there)."""
    for path in folder.iterdir():
        if (path.is_file() or path.is_symlink()) and path.suffix in OWN_SUFFIXES:
            path.unlink()  # a link is removed itself, never followed
        elif path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)


class _Writer:
    def __init__(self, folder: Path):
        self.folder = folder
        self.figures: list[fg.Figure] = []
        self.tables: list[str] = []

    def figs(self, section: Section, made: list) -> None:
        for f in made:
            if f is None:
                continue
            self.figures.append(f)
            section.parts.append(figure_html(f, self.folder))

    def table(self, section: Section, name: str, title: str, frame: pd.DataFrame | None, note: str = "") -> None:
        if frame is None or frame.empty:
            return
        atomic_write(self.folder / f"{name}.csv", frame.to_csv(index=False))
        atomic_write(self.folder / f"{name}.md", f"# {title}\n\n{markdown(frame, 5)}" + (f"\n{note}\n" if note else ""))
        self.tables.append(name)
        section.parts.append(f"<h3>{html.escape(title)}</h3>{table_html(frame)}"
                             + (f"<p class=note>{html.escape(note)}</p>" if note else "")
                             + f"<p class=note>{name}.csv, {name}.md</p>")


def _ladder(record: StudyRecord) -> dict | None:
    """The error ladder from the versions and comparisons already collected (no study is loaded twice)."""
    if len(record.versions) < 2 or any(v.comparison is None for v in record.versions):
        return None
    return {"study": record.study.folder.name,
            "versions": [ladder_row(v.number, v.study, v.comparison) for v in record.versions]}


def _comparison_section(w: _Writer, record: StudyRecord, folder: Path) -> Section:
    s = Section("Model against measurement",
                "Every test of the study at each model version's calibrated parameters, with seeds "
                "1001… (the verification and comparison seeds).")
    w.figs(s, fg.zscore_figure(record, folder) + fg.parity_figure(record, folder) + fg.curve_figures(record, folder))
    for v in record.versions:
        if v.comparison:
            w.table(s, f"comparison_v{v.number}", f"Comparison, {v.label}", tb.comparison_table(v.comparison),
                    "; ".join(v.comparison.get("notes", [])))
    if not s.parts:
        s.parts.append("<p>No comparison yet: run <code>demcal compare STUDY</code> (or the report without "
                       "--no-runs).</p>")
    return s


def _calibration_section(w: _Writer, record: StudyRecord, study: Study) -> Section:
    s = Section(f"Calibration ({record.method or 'doe'})")
    if record.summary:
        w.table(s, "calibrated_parameters", "Calibrated parameters", tb.parameters_table(record.summary, study))
        w.table(s, "verification", "Verification runs (new seeds)", tb.verification_table(record.summary))
        if record.summary.get("stopped"):
            s.parts.append(f"<p>Stopped: {html.escape(str(record.summary['stopped']))}</p>")
    return s


def _screening_section(w: _Writer, record: StudyRecord, folder: Path) -> Section:
    s = Section("Screening and steepest ascent")
    w.figs(s, cf.pareto_figures(record, folder) + cf.ascent_figure(record, folder))
    alpha = tb.stage_alpha(record.study, "screening")
    for target, anova in record.anovas("screen").items():
        w.table(s, f"anova_screen_{fg.slug(target)}", f"ANOVA (screening), response {target}; significant: p < "
                f"{alpha:g} (the screening alpha)", tb.anova_table(anova, alpha))
    w.table(s, "ascent_path", "Steepest-ascent path", record.table("ascent_path"))
    return s


def _surface_section(w: _Writer, record: StudyRecord, folder: Path) -> Section:
    s = Section("Response surface")
    w.figs(s, cf.rsm_figures(record, folder))
    alpha = tb.stage_alpha(record.study, "rsm")
    for target, anova in record.anovas("rsm").items():
        w.table(s, f"anova_rsm_{fg.slug(target)}", f"ANOVA (response surface, reduced model), response {target}; "
                f"significant: p < {alpha:g} (the surface's alpha)", tb.anova_table(anova, alpha),
                "; ".join(anova.get("notes", [])))
        w.table(s, f"fit_rsm_{fg.slug(target)}", f"Fit statistics, {target}", tb.fit_statistics(anova))
        coded, actual = tb.final_equations(anova, record.study)
        s.parts.append(f"<h3>Final equation, {html.escape(target)}</h3><p>In terms of coded factors: "
                       f"<code>{html.escape(coded)}</code></p>"
                       + (f"<p>In terms of actual factors: <code>{html.escape(actual)}</code></p>" if actual else ""))
    w.figs(s, cf.residual_figures(record, folder))
    return s


def _optimisation_section(w: _Writer, record: StudyRecord, folder: Path) -> Section:
    s = Section("Optimisation")
    w.figs(s, cf.optimisation_figures(record, folder) + cf.surrogate_figure(record, folder))
    trials = record.table("optuna_trials")
    if trials is not None and "objective" in trials:
        w.table(s, "best_trials", "The ten best trials", trials.sort_values("objective").head(10))
    w.table(s, "surrogate_rounds", "Surrogate rounds", record.table("surrogate_rounds"))
    return s


def _diagnosis_section(w: _Writer, record: StudyRecord, folder: Path) -> Section:
    s = Section("Diagnosis: what the model lacks")
    ladder = _ladder(record)
    w.figs(s, fg.diagnosis_figure(record, folder) + fg.ladder_figure(ladder, folder))
    if record.diagnosis:
        s.intro = (f"Diagnosis of version {record.diagnosis_version}: "
                   + html.escape(record.diagnosis["verdict"]))
        w.table(s, "diagnosis_candidates", "Candidate effects, ranked", tb.candidates_table(record.diagnosis))
    if ladder:
        w.table(s, "ladder", "Model versions (the error ladder)", tb.ladder_table(ladder))
    return s


def _final_states_section(w: _Writer, record: StudyRecord, study: Study, folder: Path) -> Section:
    s = Section("Final states (3-D)", "Off-screen renders of each test's first comparison run of the current "
                                      "version; the .vtp files next to them open in ParaView.")
    current = record.versions[-1] if record.versions else None
    for test in study.tests.values():
        runs_ = [r for r in (current.runs.get(test.name, []) if current else []) if r.ok]
        if runs_:
            w.figs(s, [render_final_state(runs_[0].run_dir, test.geometry, test.name, f"v{current.number}", folder)])
    return s


def _study_commit(folder: Path) -> str:
    """The git commit the study folder is at, and whether it has changes not committed."""
    try:
        head = subprocess.run(["git", "-C", str(folder), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=10)
        if head.returncode != 0:
            return "the study is not in a git repository"
        dirty = subprocess.run(["git", "-C", str(folder), "status", "--porcelain", "--", "study.toml"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        return "the study's commit is unknown (git did not answer)"
    return f"study.toml at commit {head.stdout.strip()}" + (" with changes not committed" if dirty else "")


def stamp(study: Study) -> str:
    """When and by what the page was made: the date, demcal's version, each solver's the study uses, the
    study's commit."""
    from .. import __version__
    from ..solvers import SOLVERS
    made = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    solvers = sorted({t.solver for t in study.tests.values()})
    versions = ", ".join(f"{name} {SOLVERS[name].version()}" for name in solvers)
    return f"made {made} by demcal {__version__}; {versions}; {_study_commit(study.folder)}"


def write_report(study: Study, runs: bool = True, workers: int | None = None, quiet: bool = False) -> dict:
    record = collect(study, runs=runs, workers=workers, quiet=quiet)
    folder = output_folder(study.outputs, REPORT_DIR)
    _fresh(folder)
    w = _Writer(folder)
    # the comparison section always shows (it says how to get one); the others only when they hold something
    sections = [_comparison_section(w, record, folder)]
    sections += [s for s in (_calibration_section(w, record, study), _screening_section(w, record, folder),
                             _surface_section(w, record, folder), _optimisation_section(w, record, folder),
                             _diagnosis_section(w, record, folder), _final_states_section(w, record, study, folder))
                 if s.parts]
    summary_lines = [f"study <b>{html.escape(study.name)}</b>: {html.escape(study.description)}",
                     f"model: {html.escape(study.model.contact_law)} + "
                     f"[{html.escape(', '.join(study.model.effects))}], {len(record.versions)} version(s)",
                     "tests: " + html.escape(", ".join(f"{t.name} ({t.geometry}, {t.solver})"
                                                       for t in study.tests.values())),
                     f"solver runs started for this report: {record.solver_runs} (the rest came from the store)"]
    summary_lines.append(html.escape(stamp(study)))
    summary_lines += [html.escape(note) for note in record.notes]
    page = folder / "report.html"
    atomic_write(page, page_html(f"demcal report: {study.name}", summary_lines, sections))
    return {"report": str(page), "figures": [f.name for f in w.figures], "tables": w.tables,
            "vtk": sorted(p.name for p in folder.glob("*.vtp")), "solver_runs": record.solver_runs,
            "notes": record.notes}
