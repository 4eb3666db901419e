"""The ``pamarm`` command line: ``info`` and ``step`` (more subcommands come with their issues)."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence

from pamarm.profiles import PROFILE_DOCS, PROFILES


def _info(args: argparse.Namespace) -> int:
    names = [args.profile] if args.profile else list(PROFILES)
    for name in names:
        print(f"profile {name}: {PROFILE_DOCS[name]}")
        print(f"  {'parameter':<24} {'value':>12} {'unit':<11} {'range':<22} source  meaning")
        for p in PROFILES[name].values():
            value = p.value if isinstance(p.value, (str, bool)) else f"{p.value:.6g}"
            span = "" if p.low is None else f"[{p.low:g}, {p.high:g}]"
            print(f"  {p.name:<24} {value!s:>12} {p.unit:<11} {span:<22} {p.source:<7} {p.doc}")
        print()
    return 0


def _parse_overrides(items: Sequence[str]) -> dict[str, object]:
    overrides: dict[str, object] = {}
    for item in items:
        name, sep, raw = item.partition("=")
        if not sep:
            raise ValueError(f"--set takes NAME=VALUE, got {item!r}")
        lowered = raw.strip().lower()
        if lowered in ("true", "false"):
            overrides[name] = lowered == "true"
        else:
            try:
                overrides[name] = float(raw)
            except ValueError:
                overrides[name] = raw
    return overrides


def _step(args: argparse.Namespace) -> int:
    import pamarm
    from pamarm.response import step_response

    model = pamarm.load_model(args.profile, **_parse_overrides(args.set))
    response = step_response(model, args.joint, args.volts, duration=args.duration, step_time=args.settle)
    j = args.joint
    s = response.signals
    print(f"{args.profile}: {args.volts:g} V step on joint {j} at t = {args.settle:g} s")
    print(f"{'t [s]':>7} {'u [V]':>7} {'pa [kPa]':>9} {'pb [kPa]':>9} {'dp [kPa]':>9} {'q [deg]':>8}")
    every = max(1, len(response.t) // args.rows)
    for k in range(0, len(response.t), every):
        print(f"{response.t[k]:7.3f} {s[f'u{j}'][k]:7.2f} {s[f'p{j}a'][k] / 1e3:9.1f} "
              f"{s[f'p{j}b'][k] / 1e3:9.1f} {s[f'dp{j}'][k] / 1e3:9.1f} {math.degrees(s[f'q{j}'][k]):8.2f}")
    print(f"pressure p{j}a: dead time {response.dead_time(f'p{j}a') * 1e3:.0f} ms, "
          f"63 % rise {response.rise_time(f'p{j}a') * 1e3:.0f} ms")
    print(f"angle q{j}: {math.degrees(s[f'q{j}'][0]):.2f} -> {math.degrees(s[f'q{j}'][-1]):.2f} deg, "
          f"settling time (2 %) {response.settling_time(f'q{j}'):.3f} s, "
          f"overshoot {100 * response.overshoot(f'q{j}'):.1f} %")
    return 0


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``pamarm`` command."""
    parser = argparse.ArgumentParser(prog="pamarm", description="A MuJoCo testbed for PAM-driven robot arms.")
    sub = parser.add_subparsers(dest="command", required=True)
    info = sub.add_parser("info", help="the profiles and their parameters with units and sources")
    info.add_argument("--profile", choices=list(PROFILES), help="show only this profile")
    info.set_defaults(run=_info)
    step = sub.add_parser("step", help="a voltage step on one joint: pressures, angle, settling time")
    step.add_argument("--profile", choices=list(PROFILES), default="festo")
    step.add_argument("--joint", type=int, choices=(1, 2), default=1, help="1 = upper axis, 2 = lower axis")
    step.add_argument("--volts", type=float, default=4.0, help="step voltage [V] (default 4)")
    step.add_argument("--duration", type=float, default=4.0, help="time after the step [s]")
    step.add_argument("--settle", type=float, default=1.0, help="time at the centre voltage before the step [s]")
    step.add_argument("--rows", type=_positive_int, default=20, help="about how many rows of the response to print")
    step.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                      help="override a profile parameter (repeatable), e.g. --set hysteresis=false")
    step.set_defaults(run=_step)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (2 for bad input, with a message)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except ValueError as error:
        print(f"pamarm {args.command}: error: {error}", file=sys.stderr)
        return 2
