"""``python -m replicate.contact --profile grip [--address ADDRESS] [--workers N] [--limit N]``:
the J_e-grip survey of a profile (:mod:`replicate.contact.survey`) as Ray tasks, on this
machine (a local instance on 127.0.0.1) or on a cluster, stored in
``figures/<profile>/grip_cells.csv`` after every cell (resumable), then its rank correlations
in ``figures/<profile>/grip_correlations.csv``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from replicate.cli import plain_text
from replicate.profiles import PROFILES, get_profile


def ray_submit(address: str | None, workers: int | None):
    """An executor for :func:`~replicate.contact.survey.run_survey` that runs each cell as a
    Ray task (one CPU, one BLAS thread, retried when its worker dies) and hands its row back to
    the driver, which alone writes."""

    def submit(todo, on_done) -> None:
        import ray

        from replicate.contact.survey import evaluate_task
        from replicate.study import RETRIES, connect

        connect(address, workers)
        try:
            task = ray.remote(num_cpus=1, max_retries=RETRIES)(evaluate_task)
            pending = {task.remote(t): t for t in todo}
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    on_done(pending.pop(ref), ray.get(ref))
        finally:
            ray.shutdown()

    return submit


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m replicate.contact", description=plain_text(__doc__)
    )
    parser.add_argument("--profile", choices=sorted(PROFILES), default="grip")
    parser.add_argument("--address", default=None, help="join this Ray cluster (host:port)")
    parser.add_argument("--workers", type=int, default=None, help="local instance's CPUs")
    parser.add_argument("--limit", type=int, default=None, help="bench at most this many now")
    args = parser.parse_args(argv)

    from replicate.contact.survey import survey_of_profile

    profile = get_profile(args.profile)
    table, path = survey_of_profile(
        profile, submit=ray_submit(args.address, args.workers), limit=args.limit
    )
    print(f"{len(table)} cells benched -> {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
