"""The run store for people: runs, show; and batch."""
from __future__ import annotations

import io
import json
import math
from pathlib import Path

from ..core.fileio import atomic_write, output_folder
from ..errors import DemcalError, Problem, StudyInvalid, printable
from ..numbers import NotANumber, parse_number
from .common import EXIT_OK, EXIT_RUN_FAILED, overrides, regular_file


def cmd_runs(args) -> int:
    from ..runs.listing import matches, rows
    from ..study import load
    study = load(args.study)
    test = study.test(args.test).name if args.test else None
    where = overrides(args.where, "--where")
    every = rows(study)
    found = [r for r in every if matches(r, test, where, args.failed)]
    if args.json:
        print(json.dumps([r.to_json() for r in found]))
        return EXIT_OK
    shown = [n for n, s in study.parameters.items() if s.calibrated] or list(study.parameters)[:3]
    header = ["key", "test", "state", "seed", "wall s"] + shown
    table = [header] + [[r.key, r.test, r.state, str(r.result.spec.seed) if r.result else "-",
                         f"{r.result.wall_time_s:.1f}" if r.result else "-"]
                        + [f"{r.result.spec.params.get(n, float('nan')):.6g}" if r.result else "-" for n in shown]
                        for r in found]
    widths = [max(len(row[i]) for row in table) for i in range(len(header))]
    for row in table:
        print("  ".join(printable(cell).ljust(w) for cell, w in zip(row, widths)).rstrip())
    print(f"{len(found)} run(s) in {study.store.root}" + (f" of {len(every)}" if
                                                           (test or where or args.failed) else ""))
    return EXIT_OK


def cmd_show(args) -> int:
    from ..runs.listing import KEY, files_of
    from ..runs.store import CorruptRun
    from ..study import load
    study = load(args.study)
    if not KEY.match(args.key):
        raise DemcalError(f"KEY {printable(args.key)}: a run key is 24 hexadecimal digits (see `demcal runs`)")
    try:
        result = study.store.load(args.key)
    except CorruptRun as exc:
        raise DemcalError(f"run {args.key} is damaged: {exc}; it is set aside and made again when next asked for") \
            from None
    if result is None:
        raise DemcalError(f"no finished run {args.key} in {study.store.root} (see `demcal runs`)")
    record = {**result.to_json(), "run_dir": str(result.run_dir), "files": dict(files_of(result.run_dir))}
    if args.json:
        print(json.dumps(record))
        return EXIT_OK
    spec = result.spec
    print(f"run {result.key}: {spec.geometry} on {result.solver_version}, seed {spec.seed}, "
          f"{'ok' if result.ok else 'FAILED ' + str(result.failure)}, {result.wall_time_s:.1f} s")
    print(f"  model: {spec.contact_law} + [{', '.join(spec.effects) or 'no effects'}]")
    for title, values in (("parameters", spec.params), ("conditions", spec.conds)):
        print(f"  {title}: " + ", ".join(f"{k} = {v:g}" if isinstance(v, (int, float)) else f"{k} = {v}"
                                         for k, v in values.items()))
    for name, value in result.scalars().items():
        print(f"  {name:28s} {value:12.6g}")
    print(f"  files in {result.run_dir}: " + ", ".join(f"{n} ({size} B)" for n, size in record["files"].items()))
    return EXIT_OK


def _batch_points(table: Path, defs) -> list[dict]:
    """The parameter table's rows as points; every problem of the file at once, nothing run on any."""
    import csv

    from ..errors import did_you_mean
    try:
        with open(table, newline="") as handle:
            rows = list(csv.DictReader(line for line in handle if not line.startswith("#")))
    except (OSError, UnicodeDecodeError) as exc:
        raise DemcalError(f"{table}: cannot read the table ({exc})") from None
    problems = []
    columns = list(rows[0].keys()) if rows else []
    for column in columns:
        if column not in defs:
            problems.append(Problem(str(table), column, "not a parameter of this model" + did_you_mean(column, defs),
                                    ", ".join(defs)))
    points = []
    for number, row in enumerate(rows, start=2):
        point = {}
        for column in columns:
            try:
                point[column] = parse_number(row[column] or "", column)
            except NotANumber as exc:
                problems.append(Problem(str(table), f"line {number}, {column}", str(exc), "a finite number"))
        points.append(point)
    if not rows:
        problems.append(Problem(str(table), "(file)", "no rows", "a CSV with a header of parameter names"))
    if problems:
        raise StudyInvalid(problems)
    return points


def _write_batch_table(out: Path, records: list[dict]) -> list[Path]:
    """The tidy table as CSV, and as Parquet too when pyarrow is installed."""
    import csv
    fields = list(dict.fromkeys(k for r in records for k in r))
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=fields)
    writer.writeheader()
    writer.writerows(records)
    atomic_write(out, text.getvalue())
    written = [out]
    try:
        import pandas as pd
        import pyarrow  # noqa: F401
        parquet = io.BytesIO()
        pd.DataFrame(records).to_parquet(parquet, index=False)
        atomic_write(out.with_suffix(".parquet"), parquet.getvalue())
        written.append(out.with_suffix(".parquet"))
    except ImportError:
        pass
    return written


def cmd_batch(args) -> int:
    """Every row of a parameter table x tests x replicate seeds; a tidy results table."""
    from ..runs.batch import run_many
    from ..study import load
    study = load(args.study)
    tests = [study.test(name).name for name in (args.test or list(study.tests))]
    table = regular_file(args.table, "--table")
    points = _batch_points(table, study.model.parameter_defs)
    specs, where = [], []
    for index, point in enumerate(points, start=1):
        for test in tests:
            for seed in range(1, args.replicates + 1):
                specs.append(study.spec(test, point, seed))  # validates bounds: nothing runs on bad input
                where.append((index, test, seed))
    results = run_many(specs, study.store, study.folder, [study.tests[t].timeout_s for _, t, _ in where],
                       args.workers, label="batch", quiet=args.quiet)
    out = Path(args.out) if args.out else output_folder(study.folder, "batch") / f"{table.stem}-results.csv"
    records = []
    for (index, test, seed), spec, result in zip(where, specs, results):
        record = {"row": index, "test": test, "seed": seed, "key": result.key, "ok": result.ok,
                  "reason": result.failure.reason.name.lower() if result.failure else "",
                  "cached": result.cached, "wall_time_s": round(result.wall_time_s, 3),
                  "corrections": "; ".join(f"{c['handler']}: {c['change']}" for c in result.corrections)}
        record.update({f"param.{k}": v for k, v in spec.params.items()})
        record.update({k: v for k, v in result.scalars().items() if isinstance(v, (int, float)) and math.isfinite(v)})
        records.append(record)
    written = _write_batch_table(out, records)
    failed = sum(1 for r in records if not r["ok"])
    cached = sum(1 for r in records if r["cached"])
    if args.json:
        print(json.dumps({"runs": len(records), "cached": cached, "failed": failed,
                          "written": [str(w) for w in written], "rows": records}))
        return EXIT_OK if not failed else EXIT_RUN_FAILED
    print(f"{len(records)} runs ({cached} cached, {failed} failed) -> {', '.join(str(w) for w in written)}")
    return EXIT_OK if not failed else EXIT_RUN_FAILED
