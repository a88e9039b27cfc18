"""The papers' chain, unattended: screen (Plackett-Burman) -> steepest ascent -> response surface
(Box-Behnken / CCD + ANOVA + backward elimination) -> target solve -> verification.

Every design point is run through the content-hash store, so an interrupted calibration resumes
where it stopped and a finished one reruns with no solver runs (the designs are deterministic).
Each stage writes its tables to STUDY/calibration/ as CSV and Markdown.
"""
from __future__ import annotations

import math
import re
import shutil
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..core.fileio import atomic_write, output_folder
from ..core.record import optional_field
from ..core.tables import write_json, write_table
from ..evaluation.evaluator import Evaluator, RunCount
from ..evaluation.seeds import comparison_seeds
from ..study.methods import DOE
from . import ascent as climb
from . import designs
from .anova import analyze, reduce
from .method import CalibrationMethod, CalibrationSummary
from .solve import solve

STAGES = ("screen", "ascent", "rsm", "verify")
MIN_HALF_WIDTH = 0.25  # a moved or grown box's least half-width, in the factor's range coded to [-1, 1]


def target_name(target: tuple[str, str]) -> str:
    return f"{target[0]}.{target[1]}"


def remove_stale_rounds(out, rounds: int) -> None:
    """Remove rsm_round<k>/ folders beyond this calibration's `rounds`: an earlier calibration of the same
    study that took more rounds left them, and they would read as part of this one."""
    for path in out.glob("rsm_round*"):
        match = re.fullmatch(r"rsm_round(\d+)", path.name)
        if match and int(match.group(1)) > rounds and path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)


@dataclass(frozen=True, repr=False)
class ChainSummary(CalibrationSummary):
    screen: dict  # design, significant factors, ranking per target
    ascent: dict | None = optional_field()  # best_step, best_relative_error, steps_run, bracket
    rsm: dict | None = optional_field()  # predicted, met, rule, solutions, solution_ranges


@dataclass
class Calibration(CalibrationMethod):
    """`method = "doe"`: the papers' chain, screen -> ascent -> rsm -> verify."""
    settings = DOE
    summary_type = ChainSummary
    runs: dict[str, RunCount] = field(default_factory=dict)  # per stage
    points: dict[str, int] = field(default_factory=dict)  # per stage

    def __post_init__(self):
        super().__post_init__()
        self.targets = list(self.config.targets)
        self.measured = [self.study.tests[t].measurements[o] for t, o in self.targets]
        settings = self.study.parameters
        self.factors = [designs.Factor(n, settings[n].low, settings[n].high, settings[n].log,
                                       self.study.model.parameter_defs[n].unit) for n in self.config.factors]
        self.fixed = self.study.parameter_values()

    # --- running points -------------------------------------------------------------------------
    def evaluate(self, stage: str, points: list[dict[str, float]], seeds: list[int]) -> pd.DataFrame:
        """Mean and scatter of every target at each point (failed replicates excluded, counted)."""
        tests = sorted({t for t, _ in self.targets})
        evaluator = Evaluator(self.workers or None, self.quiet, self.runs.setdefault(stage, RunCount()))
        repeats: dict[tuple, int] = {}
        jobs, own_seeds = [], []
        for point in points:
            values = {**self.fixed, **point}
            # a design's repeated point (its centre runs) is a true replicate: new seeds, so a test with
            # seed scatter gives the pure error (a deterministic test gives the same numbers again)
            key = tuple(sorted(values.items()))
            repeat = repeats[key] = repeats.get(key, -1) + 1
            jobs.append((self.study, values, tests))
            own_seeds.append([seed + repeat * len(seeds) for seed in seeds])
        by_point = evaluator.run(jobs, seeds, f"calibration stage {stage}", point_seeds=own_seeds)
        self.points[stage] = self.points.get(stage, 0) + len(points)
        rows = []
        for i in range(len(points)):
            row = {"point": i + 1}
            for test, observable in self.targets:
                got = by_point[i][test]
                ok = [r.responses[observable] for r in got if r.ok]
                name = f"{test}.{observable}"
                row[name] = float(np.mean(ok)) if ok else math.nan
                row[f"{name}_std"] = float(np.std(ok, ddof=1)) if len(ok) > 1 else math.nan
                row[f"{name}_n"] = len(ok)
                failures = sorted({str(r.failure) for r in got if not r.ok})
                if failures:
                    row["failures"] = "; ".join(failures)
            rows.append(row)
        frame = pd.DataFrame(rows)
        if "failures" in frame:
            bad = frame["failures"].notna().sum()
            self.notes.append(f"{stage}: {bad} point(s) had failed runs (listed in the stage table); points with "
                              "no successful replicate are excluded from the fit")
        return frame

    def _names(self) -> list[str]:
        return [target_name(t) for t in self.targets]

    def _point(self, factors: list[designs.Factor], coded_row) -> dict[str, float]:
        return {f.name: float(f.to_actual(coded_row[f.name])) for f in factors}

    def _admissible(self, point: dict[str, float]) -> bool:
        defs = self.study.model.parameter_defs
        return all(defs[n].admits(v) for n, v in point.items())

    # --- stages ---------------------------------------------------------------------------------
    def screen(self) -> dict:
        cfg = self.config.table("screening")
        design = designs.build(cfg["design"], self.factors, runs=cfg["runs"] or None, centre=cfg["centre"],
                               generators=cfg["generators"])
        names = [f.name for f in self.factors]
        points = [self._point(self.factors, row) for _, row in design.coded.iterrows()]
        responses = self.evaluate("screen", points, list(range(1, self.config.replicates + 1)))
        table = pd.concat([design.table().reset_index(drop=True), responses.drop(columns="point")], axis=1)
        output_folder(self.study.outputs, "calibration")
        write_table(self.out, "screen_design", table, f"Screening: {design.kind} ({'; '.join(design.notes)})")
        coded = design.coded.reset_index(drop=True)[names]
        analyses, significant = {}, []
        for name in self._names():
            data = pd.concat([coded, responses[[name]]], axis=1).dropna()
            result = analyze(data, name, names, "linear", actual=self._actual_for_fit(data, self.factors))
            analyses[name] = result
            write_json(self.out, f"screen_anova_{name}", result.to_json())
            atomic_write(self.out / f"screen_anova_{name}.md", result.markdown())
            significant += [t for t in result.significant(cfg["alpha"]) if t in names and t not in significant]
        if not significant:
            top = [analyses[n].ranking[0] for n in self._names()]
            significant = list(dict.fromkeys(top))
            self.notes.append(f"screening: no factor significant at alpha {cfg['alpha']}; climbing along the "
                              f"largest effect(s): {', '.join(significant)}")
        return {"design": design, "responses": responses, "analyses": analyses, "significant": significant}

    def _actual_for_fit(self, data: pd.DataFrame, factors: list[designs.Factor]) -> pd.DataFrame:
        """Actual-unit columns (log10 for log factors) for the actual-unit coefficients."""
        out = data.copy()
        for f in factors:
            if f.name in out:
                actual = f.to_actual(out[f.name])
                out[f.name] = np.log10(actual) if f.log else actual
        return out

    def ascent(self, screened: dict) -> dict:
        cfg = self.config.table("ascent")
        names = [f.name for f in self.factors]
        moving = screened["significant"]
        coefs = [screened["analyses"][n].coefficients_coded for n in self._names()]
        step_vector = climb.direction(coefs, [c["intercept"] for c in coefs],
                                      [m.value for m in self.measured],
                                      [m.std if m.std > 0 else 0.05 * abs(m.value) for m in self.measured],
                                      moving, cfg["step"])
        full_step = np.array([step_vector[moving.index(n)] if n in moving else 0.0 for n in names])
        coded_points, rows, errors = [], [], []
        k, batch = 0, max(1, self.workers or 2)
        stop = False
        while not stop and k <= cfg["max_steps"]:
            chunk = []
            while len(chunk) < batch and k <= cfg["max_steps"]:
                x = k * full_step
                point = self._point(self.factors, dict(zip(names, x)))
                if not self._admissible(point):
                    self.notes.append(f"ascent: step {k} would leave the parameters' physical bounds; path ends")
                    stop = True
                    break
                chunk.append((k, x, point))
                k += 1
            if not chunk:
                break
            frame = self.evaluate("ascent", [p for _, _, p in chunk], list(range(1, self.config.replicates + 1)))
            for (step, x, point), (_, row) in zip(chunk, frame.iterrows()):
                values = [row[n] for n in self._names()]
                error = climb.relative_error(values, [m.value for m in self.measured])
                coded_points.append(x)
                errors.append(error)
                rows.append({"step": step, **{f"{n}_coded": x[i] for i, n in enumerate(names)}, **point,
                             **{n: row[n] for n in self._names()}, "relative_error": error})
                if len(errors) > 1 and (math.isnan(error) or error > errors[-2]):
                    stop = True
                    break
        path = pd.DataFrame(rows)
        write_table(self.out, "ascent_path", path, f"Steepest ascent along {', '.join(moving)} "
                    f"(step {cfg['step']} coded units on the largest effect)")
        finite = [e if not math.isnan(e) else math.inf for e in errors]
        best = int(np.argmin(finite))
        lo, hi, f_before, f_after = climb.bracket(
            coded_points, best, full_step, lambda x: self._admissible(self._point(self.factors, dict(zip(names, x)))))
        for side, fraction in (("before", f_before), ("after", f_after)):
            if fraction < 1.0:
                self.notes.append(f"ascent: the response surface's range {side} the best step is {fraction:g} of a "
                                  "step, so that it stays within the parameters' physical bounds")
        bracket = []
        for i, f in enumerate(self.factors):
            if f.name in moving and abs(full_step[i]) > 1e-12:
                low, high = sorted((float(f.to_actual(lo[i])), float(f.to_actual(hi[i]))))
                bracket.append(designs.Factor(f.name, low, high, f.log, f.unit))
        return {"path": path, "best_step": int(path["step"].iloc[best]), "best_error": errors[best],
                "bracket": bracket, "best_point": self._point(self.factors, dict(zip(names, coded_points[best])))}

    def rsm(self, climbed: dict) -> dict:
        """Response-surface rounds (sequential RSM). After a round whose chosen point lies on its box's
        edge, a round centred on that point, twice as wide in the edge's factors and reaching ahead (the
        box moves, faster each time); after one that cannot meet its targets from a point inside its
        box, one twice its size (the box grows); after one whose
        surface misses its own design runs by more than the measurements' std (lack of fit), one half its
        size around the chosen point (a quadratic is closer to the truth on a smaller box). At most
        `rounds`; the decision uses the design runs only, never the verification."""
        cfg = self.config.table("rsm")
        box = climbed["bracket"]
        names = [f.name for f in box]
        held = {f.name: climbed["best_point"][f.name] for f in self.factors if f.name not in names}
        study = {f.name: f for f in self.factors}
        hull = {b.name: self._hull(study[b.name], b) for b in box}
        rounds = []
        for number in range(1, cfg["rounds"] + 1):
            surface = self._rsm_round(box, held, output_folder(self.out, f"rsm_round{number}"))
            coded = dict(zip(names, surface.pop("coded")))
            step = self._next_box(box, coded, surface, hull, cfg["alpha"])
            rounds.append({"round": number, "box": {f.name: [f.low, f.high] for f in box}, "met": surface["met"],
                           "chosen": {n: surface["chosen"][n] for n in names}, "next": step[0]})
            if step[1] is None:
                break
            if number == cfg["rounds"]:
                rounds[-1]["next"] = f"{step[0]}, but the {cfg['rounds']} round(s) of calibration.rsm.rounds are used"
                self.notes.append(f"rsm: the last round would have been followed by another ({step[0]}); "
                                  "more rounds (calibration.rsm.rounds) may come closer")
                break
            box = step[1]
        for path in (self.out / f"rsm_round{len(rounds)}").iterdir():  # the answer's round, where reports look
            atomic_write(self.out / path.name, path.read_text())
        remove_stale_rounds(self.out, len(rounds))
        surface["rounds"] = rounds
        self.notes += surface["notes"]  # the answer's round's (an earlier round's unmet target was moved on from)
        return surface

    @staticmethod
    def _hull(factor: designs.Factor, bracket: designs.Factor) -> tuple[float, float]:
        """Where a round's box may go: the study's range, and wherever the ascent's bracket went beyond it."""
        return min(factor.low, bracket.low), max(factor.high, bracket.high)

    def _next_box(self, box: list[designs.Factor], coded: dict[str, float], surface: dict,
                  hull: dict[str, tuple[float, float]], alpha: float) -> tuple[str, list[designs.Factor] | None]:
        """(why, the next round's box) after a round; the box None when the round's answer stands."""
        def shifted(half: float, ahead: dict[str, float] | None = None, floor: bool = True) -> list[designs.Factor]:
            """The box around the chosen point, `half` of this box's half-widths each way; a factor in
            `ahead` (name -> direction) spans [x - 1, x + 3] in that direction instead: twice the width,
            reaching ahead, so a narrow box walks to a far answer in a few rounds. With `floor`, no factor
            spans less than a quarter of its range: the ascent brackets a factor that it barely moved by
            a sliver, and a sliver of a box cannot move that factor to its answer."""
            out = []
            for f in box:
                x, d = coded[f.name], (ahead or {}).get(f.name)
                reach = sorted((x - d, x + 3 * d)) if d else (x - half, x + half)
                whole = designs.Factor(f.name, *hull[f.name], f.log)  # the hull coded to [-1, 1], log or not
                wide = [float(whole.to_coded(f.to_actual(end))) for end in reach]
                if floor and wide[1] - wide[0] < 2 * MIN_HALF_WIDTH:
                    middle = (wide[0] + wide[1]) / 2
                    wide = [middle - MIN_HALF_WIDTH, middle + MIN_HALF_WIDTH]
                span = wide[1] - wide[0]
                if wide[0] < -1.0:  # slide back inside, keeping the width where the hull allows it
                    wide = [-1.0, min(1.0, -1.0 + span)]
                if wide[1] > 1.0:
                    wide = [max(-1.0, 1.0 - span), 1.0]
                out.append(designs.Factor(f.name, float(whole.to_actual(wide[0])), float(whole.to_actual(wide[1])),
                                          f.log, f.unit))
            return out

        hull_edge = {f.name: (float(f.to_coded(hull[f.name][0])), float(f.to_coded(hull[f.name][1]))) for f in box}
        on_edge = [n for n, x in coded.items()
                   if (x >= 0.95 and hull_edge[n][1] > 1.0 + 1e-6) or (x <= -0.95 and hull_edge[n][0] < -1.0 - 1e-6)]
        if on_edge:
            return (f"moved: the chosen point is on the box's edge in {', '.join(on_edge)} (the box spans twice "
                    "as far there)"), shifted(1.0, {n: math.copysign(1.0, coded[n]) for n in on_edge})
        if not surface["met"]:
            limit = [n for n, x in coded.items() if abs(x) >= 0.95]
            if limit:
                return (f"stopped: no point in the box meets every target and the chosen point is on the study's "
                        f"range limit in {', '.join(limit)}: the answer may lie beyond the study's ranges"), None
            # inside the box and still short: the responses change too little across it (a flat or stepped
            # response, e.g. an onset angle read in tilt steps); a box twice the size sees more of them
            return "grown: no point in the box meets every target, the chosen point is inside it", shifted(2.0)
        loose = []
        for (name, fit), measured in zip(surface["fits"].items(), self.measured):
            lack, pure = fit.lack_of_fit, fit.pure_error
            if lack is not None and lack.get("p") is not None and lack["p"] >= alpha:
                continue  # the lack of fit is not significant: the surface is as good as its runs' scatter
            model_ms = lack["ms"] - (pure["ms"] if pure else 0.0) if lack is not None else fit.residual["ms"]
            if measured.std > 0 and math.sqrt(max(model_ms, 0.0)) > measured.std:
                loose.append(f"{name} ({math.sqrt(model_ms):.3g} against a measured std of {measured.std:.3g})")
        if loose:
            return f"shrunk: the surface misses its own runs by more than the measurement's std in " \
                   f"{'; '.join(loose)}", shifted(0.5, floor=False)
        return "stopped: the chosen point is inside the box and the surface is as precise as the measurements", None

    def _rsm_round(self, factors: list[designs.Factor], held: dict[str, float], out) -> dict:
        cfg = self.config.table("rsm")
        names = [f.name for f in factors]
        if len(factors) == 1:
            # five levels: a quadratic in one factor keeps 2 residual df even when replicates are identical
            coded = pd.DataFrame({names[0]: [-1.0, -0.5, 0.0, 0.5, 1.0] + [0.0] * (cfg["centre"] - 1)})
            design = designs.Design("five_level", factors, coded,
                                    notes=["one factor: levels -1, -0.5, 0, +0.5, +1 + centre"])
        elif cfg["design"] == "box_behnken" and len(factors) >= 3:
            design = designs.box_behnken(factors, cfg["centre"])
        else:
            if cfg["design"] == "box_behnken":
                self.notes.append("rsm: Box-Behnken needs 3 factors or more; using a face-centred CCD")
            design = designs.central_composite(factors, cfg["face"] if cfg["design"] != "box_behnken"
                                               else "face_centred", cfg["centre"])
        coded = design.coded.reset_index(drop=True)
        points = [{**held, **self._point(factors, row)} for _, row in coded.iterrows()]
        responses = self.evaluate("rsm", points, list(range(1, self.config.replicates + 1)))
        table = pd.concat([design.table().reset_index(drop=True), responses.drop(columns="point")], axis=1)
        write_table(out, "rsm_design", table, f"Response surface: {design.kind} ({'; '.join(design.notes)}); "
                    f"held: {held}")
        model = cfg["model"] if len(factors) > 1 or cfg["model"] != "interaction" else "linear"
        fits = {}
        for name in self._names():
            data = pd.concat([coded[names], responses[[name]]], axis=1).dropna()
            actual = self._actual_for_fit(data, factors)
            full = analyze(data, name, names, model, actual=actual)
            reduced = reduce(data, name, names, model, cfg["alpha"], actual=actual)
            fits[name] = reduced
            write_json(out, f"rsm_anova_{name}", {"full": full.to_json(), "reduced": reduced.to_json()})
            steps = "\n".join(f"- removed {s['removed']} (p = {s['p']:.4f})" for s in reduced.steps) or "- none"
            atomic_write(out / f"rsm_anova_{name}.md",
                "## Full model\n\n" + full.markdown() + "\n## Backward elimination\n\n" + steps +
                "\n\n## Reduced model\n\n" + reduced.markdown())
        predictors = [(lambda x, a=fits[n]: a.predict_point(dict(zip(names, x)))) for n in self._names()]
        solution = solve(predictors, [m.value for m in self.measured], len(names))
        chosen = {**held, **self._point(factors, dict(zip(names, solution.chosen)))}
        spread = [{**self._point(factors, dict(zip(names, x)))} for x in solution.solutions]
        spread_frame = pd.DataFrame(spread)
        write_table(out, "rsm_solutions", spread_frame,
                    f"Points meeting the target(s) ({len(spread)} distinct); chosen: {solution.rule}")
        result = {"chosen": chosen, "predicted": dict(zip(self._names(), solution.predicted)),
                  "met": solution.met, "rule": solution.rule, "solutions": len(spread),
                  "solution_ranges": {n: [float(spread_frame[n].min()), float(spread_frame[n].max())]
                                      for n in names},
                  "notes": solution.notes, "fits": fits}
        write_json(out, "rsm_solution", {k: v for k, v in result.items() if k != "fits"})
        result["coded"] = [float(x) for x in solution.chosen]
        return result

    def verify(self, point: dict[str, float]) -> dict:
        k = self.config.verify_replicates
        seeds = comparison_seeds(k)  # not the design seeds; the same as `demcal compare`'s, which reuses them
        frame = self.evaluate("verify", [point], seeds)
        row = frame.iloc[0]
        out = {}
        for (test, observable), measured in zip(self.targets, self.measured):
            name = target_name((test, observable))
            mean, std, n = row[name], row[f"{name}_std"], int(row[f"{name}_n"])
            sim_std = 0.0 if math.isnan(std) else std
            combined = math.sqrt(measured.std**2 + (sim_std**2 / n if n else 0.0))
            residual = mean - measured.value
            out[name] = {"measured": measured.value, "measured_std": measured.std, "simulated": mean,
                         "simulated_std": None if math.isnan(std) else std, "replicates": n,
                         "relative_error": abs(residual) / abs(measured.value),
                         "z": residual / combined if combined > 0 else None,
                         "within_uncertainty": bool(abs(residual) <= 2 * combined)}
        write_table(self.out, "verification", pd.DataFrame([{"target": n, **v} for n, v in out.items()]),
                    "Verification at the chosen point (seeds differ from the design runs)")
        return out

    @staticmethod
    def describe(summary: ChainSummary) -> list[str]:
        screen = summary.screen
        lines = [f"calibration of {summary.study}: targets {', '.join(summary.targets)}",
                 f"  screen ({screen['design']}): significant {', '.join(screen['significant'])}"]
        if summary.ascent is not None:
            a = summary.ascent
            lines.append(f"  ascent: best at step {a['best_step']} of {a['steps_run']} run, relative error "
                         f"{a['best_relative_error']:.3%}; bracket "
                         + ", ".join(f"{n} {lo:.4g}..{hi:.4g}" for n, (lo, hi) in a["bracket"].items()))
        if summary.rsm is not None:
            r = summary.rsm
            rounds = r.get("rounds", [])
            for step in rounds if len(rounds) > 1 else []:  # one round: the summary as it always was
                lines.append(f"  rsm round {step['round']}: box " + ", ".join(
                    f"{n} {lo:.4g}..{hi:.4g}" for n, (lo, hi) in step["box"].items()) + f"; {step['next']}")
            lines.append(f"  rsm: target {'met' if r['met'] else 'NOT met'} on {r['solutions']} distinct "
                         f"solution(s); chosen {r['rule']}")
            for name, value in (summary.calibrated or {}).items():
                lo, hi = r["solution_ranges"].get(name, (value, value))
                lines.append(f"    {name:32s} {value:12.5g}   (solutions span {lo:.4g}..{hi:.4g})")
            lines += [f"    predicted {name}: {value:.5g}" for name, value in r["predicted"].items()]
        return lines

    def run(self, until: str = "verify") -> dict:
        summary: dict = {"study": self.study.name, "targets": self._names(),
                         "factors": [f.name for f in self.factors]}
        screened = self.screen()
        summary["screen"] = {"design": screened["design"].kind, "significant": screened["significant"],
                             "ranking": {n: a.ranking for n, a in screened["analyses"].items()}}
        if until != "screen":
            climbed = self.ascent(screened)
            summary["ascent"] = {"best_step": climbed["best_step"], "best_relative_error": climbed["best_error"],
                                 "steps_run": len(climbed["path"]), "bracket": {
                                     f.name: [f.low, f.high] for f in climbed["bracket"]}}
            if until not in ("ascent",):
                surface = self.rsm(climbed)
                summary["rsm"] = {k: surface[k] for k in ("predicted", "met", "rule", "solutions",
                                                         "solution_ranges", "rounds")}
                summary["parameters"] = {**self.fixed, **surface["chosen"]}
                summary["calibrated"] = surface["chosen"]
                if until == "verify":
                    summary["verification"] = self.verify(surface["chosen"])
        summary["runs"] = {stage: {"points": self.points.get(stage, 0), **vars(s)} for stage, s in self.runs.items()}
        summary["notes"] = self.notes
        write_json(self.out, "summary", summary)
        return summary
