"""doe design / doe analyze: designs and ANOVA on tables made elsewhere."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from ..core.fileio import atomic_write
from ..errors import DemcalError
from ..numbers import NotANumber, parse_number
from .common import EXIT_OK, regular_file


def _factor_specs(text: str):
    """"name:low:high[:log],..." -> Factors."""
    from ..evaluation.factors import DesignError, Factor
    factors = []
    for item in text.split(","):
        parts = item.strip().split(":")
        if len(parts) not in (3, 4) or (len(parts) == 4 and parts[3] != "log"):
            raise DemcalError(f"--factors: '{item}' should be name:low:high or name:low:high:log")
        try:
            factors.append(Factor(parts[0], parse_number(parts[1], "low"), parse_number(parts[2], "high"),
                                  len(parts) == 4))
        except (NotANumber, DesignError) as exc:
            raise DemcalError(f"--factors: {exc}") from None
    return factors


def cmd_doe_design(args) -> int:
    from ..calibrate import designs
    factors = _factor_specs(args.factors)
    try:
        design = designs.build(args.kind, factors, runs=args.runs, centre=args.centre, generators=args.generators or "",
                               face=args.face, alpha=args.alpha, seed=args.seed or 1)
    except designs.DesignError as exc:
        raise DemcalError(str(exc)) from None
    if args.seed is not None and args.kind not in ("latin_hypercube", "sobol"):
        design = design.randomised(args.seed)
    table = design.table()
    text = table.to_csv(index=False)
    if args.out:
        atomic_write(Path(args.out), text)
    if args.json:
        print(json.dumps({"kind": args.kind, "runs": len(table), "notes": list(design.notes),
                          "log_scaled": [f.name for f in factors if f.log], "written": args.out,
                          "rows": table.to_dict(orient="records")}))
    elif args.out:
        print(f"wrote {args.out}: {len(table)} runs; {'; '.join(design.notes)}"
              + ("; log-scaled: " + ", ".join(f.name for f in factors if f.log) if any(f.log for f in factors) else ""))
    else:
        sys.stdout.write(text)
    return EXIT_OK


def cmd_doe_analyze(args) -> int:
    import pandas as pd

    from ..calibrate.anova import ModelError, analyze, reduce
    try:
        data = pd.read_csv(regular_file(args.table, "TABLE"), comment="#")
    except (OSError, ValueError) as exc:
        raise DemcalError(f"{args.table}: cannot read the table ({exc})") from None
    if args.response not in data:
        raise DemcalError(f"{args.table}: no column '{args.response}' (columns: {', '.join(data.columns)})")
    factors = args.factors.split(",") if args.factors else [
        c for c in data.columns if c not in (args.response, "run", "std_order") and data[c].nunique() > 1
        and pd.api.types.is_numeric_dtype(data[c])]
    missing = [f for f in factors if f not in data]
    if missing:
        raise DemcalError(f"{args.table}: no factor column {', '.join(missing)} (columns: {', '.join(data.columns)})")
    actual = data.copy()
    coded = data.copy()
    if not args.coded:
        lows = [parse_number(v, "--low") for v in args.low.split(",")] if args.low else [data[f].min() for f in factors]
        highs = [parse_number(v, "--high") for v in args.high.split(",")] if args.high else [data[f].max() for f in factors]
        if len(lows) != len(factors) or len(highs) != len(factors):
            raise DemcalError("--low and --high need one value per factor")
        for f, lo, hi in zip(factors, lows, highs):
            if not lo < hi:
                raise DemcalError(f"factor {f}: low {lo:g} must be below high {hi:g}")
            coded[f] = (data[f] - (lo + hi) / 2) / ((hi - lo) / 2)
    try:
        if args.reduce is not None:
            result = reduce(coded, args.response, factors, args.model, args.reduce,
                            actual=None if args.coded else actual)
        else:
            result = analyze(coded, args.response, factors, args.model, actual=None if args.coded else actual)
    except ModelError as exc:
        raise DemcalError(str(exc)) from None
    if args.json:
        out = result.to_json()
        if args.coded:
            out["notes"].append("factors given in coded units: actual-unit coefficients need --low/--high")
        print(json.dumps(out))
        return EXIT_OK
    print(result.markdown())
    print("Coefficients (coded):")
    for term, value in result.coefficients_coded.items():
        print(f"  {term:16s} {value:+.6g}")
    if result.coefficients_actual:
        print("Coefficients (actual units):")
        for term, value in result.coefficients_actual.items():
            print(f"  {term:16s} {value:+.6g}")
    print("Ranking (largest sum of squares first): " + ", ".join(result.ranking))
    for step in result.steps:
        print(f"  eliminated {step['removed']} (p = {step['p']:.4f})")
    return EXIT_OK
