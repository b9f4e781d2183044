"""``python -m replicate.study --profile study [--address ADDRESS] [--workers N] [--limit N]``:
walk what of a profile's study is not done yet on Ray (:func:`replicate.study.run_study`)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Sequence
from typing import Any

from replicate.profiles import PROFILES, Profile, get_profile


def parse_override(text: str) -> tuple[str, Any]:
    """``FIELD=VALUE`` of a profile field, VALUE read as the field's type."""
    name, sep, value = text.partition("=")
    types = {f.name: type(getattr(Profile(), f.name)) for f in dataclasses.fields(Profile)}
    if not sep or name not in types:
        raise argparse.ArgumentTypeError(
            f"--set {text!r}: expected FIELD=VALUE with FIELD a profile field "
            f"(replicate.profiles.Profile)"
        )
    kind = types[name]
    if kind is bool:
        if value.lower() not in ("true", "false"):
            raise argparse.ArgumentTypeError(f"--set {name}: true or false, got {value!r}")
        return name, value.lower() == "true"
    try:
        return name, kind(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--set {name}: a {kind.__name__}, got {value!r}"
        ) from None


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m replicate.study",
        description=(
            "Walk what of a profile's alpha_d study is not done yet, as Ray tasks on this "
            "machine (a local instance on 127.0.0.1) or on a cluster, and commit each walk "
            "under figures/<profile>/ (resumable)."
        ),
    )
    parser.add_argument("--profile", choices=sorted(PROFILES), default="study")
    parser.add_argument(
        "--address",
        default=None,
        help="join this Ray cluster (host:port); default: a local instance on 127.0.0.1",
    )
    parser.add_argument("--workers", type=int, default=None, help="local instance's CPUs")
    parser.add_argument("--limit", type=int, default=None, help="walk at most this many now")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        type=parse_override,
        default=[],
        metavar="FIELD=VALUE",
        help="override a profile field (repeatable)",
    )
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    from replicate.study import run_study

    profile = get_profile(args.profile, **dict(args.overrides))
    start = time.monotonic()
    try:
        study = run_study(
            profile,
            address=args.address,
            workers=args.workers,
            limit=args.limit,
            progress=not args.no_progress,
        )
    except KeyboardInterrupt:
        from replicate.study import collect_study

        done = collect_study(profile, adopt=False)
        print(
            f"\ninterrupted: {len(done.rows)} of {done.total} walks of study {profile.name} are "
            "written; run the same command again to resume",
            flush=True,
        )
        return 130
    print(
        f"study {profile.name}: {len(study.rows)} of {study.total} walks done "
        f"({time.monotonic() - start:.0f} s this time); table: figures/{profile.name}/"
        "study_runs.csv",
        flush=True,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
