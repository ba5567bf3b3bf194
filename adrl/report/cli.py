"""What ``adrl report`` and ``adrl dashboard`` do once ``adrl.cli`` has parsed their flags."""

from __future__ import annotations

import argparse
import sys

from adrl.report.load import GROUP, ReportError


def run_report(args: argparse.Namespace) -> int:
    """Build one report, or print a comparison; problems go to stderr, exit 2 on bad input."""
    try:
        if args.compare:
            if args.sweep_dir:
                raise ReportError("give either SWEEP_DIR or --compare OLD NEW, not both")
            return _compare(args)
        if not args.sweep_dir:
            raise ReportError("give SWEEP_DIR (or --compare OLD NEW)")
        from adrl.report.analysis import group_record
        from adrl.report.build import build_report
        from adrl.results import answer_label, answer_text

        report = build_report(args.sweep_dir, args.out, selection=args.select, seed=args.seed,
                              n_boot=args.n_boot, make_plots=not args.no_plots)
    except ReportError as err:
        print(f"adrl: error: {err}", file=sys.stderr)
        return 2
    for p in report.problems:
        print(f"adrl report: warning: {p}", file=sys.stderr)
    for line in report.answers:  # the race's answer per group comes first
        print(line)
    raced = {line.partition(": ")[0] for line in report.answers}
    best = report.tables["best_aux_delay"]
    per = report.tables["per_aux_delay"].csv
    for _, r in best.csv.iterrows():
        label = answer_label(str(r["env"]), int(r["delay"]), float(r["noise"]), str(r["algo"]))
        if label in raced:
            continue  # its race's sentence, printed above, is the answer
        same = per[(per[list(GROUP)] == r[list(GROUP)]).all(axis=1)]
        sentence = answer_text(label, group_record({str(k): v for k, v in r.items()}, same))
        stopped = same[(same["n_seeds"] == 0) & (same["n_pruned"] > 0)]["aux_delay"].tolist()
        if stopped:  # judged on partial curves only: say so next to the answer
            sentence += (f" Pruned early (partial curves only): Δτ = "
                         f"{', '.join(str(int(d)) for d in stopped)}.")
        print(sentence)
    print(f"report written to {report.out_dir} ({len(best.rows)} groups with a Δτ_best, "
          f"{len(report.plots)} figures, {len(report.problems)} problems)")
    return 0


def _compare(args: argparse.Namespace) -> int:
    from adrl.report.diff import compare_sweeps
    from adrl.report.tables import to_markdown

    old, new = args.compare
    table, problems = compare_sweeps(old, new, selection=args.select, seed=args.seed,
                                     n_boot=args.n_boot)
    for p in problems:
        print(f"adrl report: warning: {p}", file=sys.stderr)
    print(to_markdown(table), end="")
    if args.out:
        from pathlib import Path

        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(to_markdown(table))
    return 0


def run_dashboard(args: argparse.Namespace) -> int:
    """Serve optuna-dashboard until Ctrl-C; exit 2 when the sweep has no journal."""
    from adrl.report.dashboard import serve

    try:
        serve(args.sweep_dir, host=args.host, port=args.port)
    except ReportError as err:
        print(f"adrl: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0
    return 0
