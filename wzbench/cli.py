"""The `wzbench` command line: `scenarios build|validate`, `run`, ... Bad input -> one line, exit code 2."""
from __future__ import annotations

import argparse
import sys

from wzbench.errors import InputError


class OneLineParser(argparse.ArgumentParser):
    """argparse with the project's error rule: a usage error is one line on stderr and exit code 2 (for every
    command line of the project: `wzbench`, `wzbench-train`)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def dispatch(args, prog: str) -> int:
    """Run a parsed command (`args.func`): an InputError becomes one line on stderr and exit code 2."""
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="wzbench", description="closed-loop work-zone driving benchmark")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    from wzbench.scenarios.cli import add_parser as add_scenarios

    add_scenarios(sub)
    from wzbench.stats.cli import add_compare_parser

    add_compare_parser(sub)
    from wzbench.site.cli import add_report_parser

    add_report_parser(sub)
    from wzbench.openloop.cli import add_parser as add_openloop
    from wzbench.wave.cli import add_parser as add_wave

    add_wave(sub)
    add_openloop(sub)
    try:
        from wzbench.runner.cli import add_run_parser
    except ImportError:
        add_run_parser = None
    if add_run_parser is not None:
        add_run_parser(sub)
    from wzbench.runner.audit import add_audit_parser

    add_audit_parser(sub)
    from wzbench.sensors.preview import add_parser as add_sensors

    add_sensors(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    return dispatch(parser.parse_args(argv), "wzbench")


if __name__ == "__main__":
    sys.exit(main())
