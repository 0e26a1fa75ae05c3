"""``skycache report``: REPORT.md, PNG plots and results.json from a results file (docs/harness.md)."""

from __future__ import annotations

import argparse
import datetime as _dt

from skycache.cli.bench_cmd import DEFAULT_RESULTS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="write REPORT.md, plots and results.json from a results file")
    p.add_argument(
        "--results",
        metavar="FILE",
        help=f"SQLite results file of `skycache bench` (default "
        f"{DEFAULT_RESULTS} unless only --benchmarks is given)",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        help="output folder (default runs/report-<date>; the tracked reports/ "
        "folder holds the published reports)",
    )
    p.add_argument(
        "--mode",
        choices=("auto", "full", "quick"),
        default="auto",
        help="which cases to report per experiment (auto: full ones when present, else quick)",
    )
    p.add_argument(
        "--benchmarks",
        nargs="+",
        default=[],
        metavar="FILE.json",
        help="pytest-benchmark --benchmark-json files to render as tables",
    )
    p.add_argument(
        "--notes", metavar="FILE.md", help="Markdown placed under the report's heading (e.g. reductions)"
    )
    p.add_argument(
        "--experiment",
        action="append",
        default=[],
        dest="experiments",
        metavar="NAME",
        help="report only this stored experiment (repeatable): a paper experiment or a sweep's name",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from skycache.bench.report.document import write_report
    from skycache.errors import OutputError
    from skycache.paths import check_output_dir

    results = args.results or (None if args.benchmarks else DEFAULT_RESULTS)
    out = args.out or f"runs/report-{_dt.date.today().isoformat()}"
    check_output_dir(out, "--out", OutputError, create=False)  # a file, below a file, a link loop
    report = write_report(results, out, args.mode, args.benchmarks, args.notes, args.experiments)
    print(
        f"wrote {len(report.files)} files into {report.out}: "
        f"{', '.join(p.name for p in report.files[:6])}{' ...' if len(report.files) > 6 else ''}"
    )
    return 0
