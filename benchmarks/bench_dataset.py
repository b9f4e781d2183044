"""Benchmark: dataset synthesis throughput, labelled maps per second (notebook 02).

Prints the median rate of building default-profile training shards with 1 worker (the reference)
and with 2 workers (this machine's cores), their ratio, and the time the paper-scale dataset
(13 feet x 20,000 maps + 12 x 2,000 unseen) would take at the 2-worker rate. Target: >= 290
labelled maps per second on 2 cores (the paper-scale dataset, 284,000 maps, in about 16 minutes).

    python benchmarks/bench_dataset.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics

from replicate.dataset import DatasetConfig, measure_throughput
from replicate.paper import DATASET

TARGET = 290.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    config = DatasetConfig.from_profile("default")
    one = statistics.median(measure_throughput(config, 1, 2) for _ in range(args.repeats))
    two = statistics.median(measure_throughput(config, 2, 4) for _ in range(args.repeats))
    paper_rows = DATASET["feet"] * DATASET["maps_per_foot"] + 12 * 2_000  # + our unseen feet
    print(f"1 worker (reference):  median {one:,.0f} labelled maps/s")
    print(f"2 workers:             median {two:,.0f} labelled maps/s (ratio {two / one:.2f}x)")
    print(
        f"paper scale ({paper_rows:,} labelled maps) at 2 workers: {paper_rows / two / 60:.1f} min"
    )
    print(f"target >= {TARGET:.0f} labelled maps/s: {'met' if two >= TARGET else 'NOT met'}")


if __name__ == "__main__":
    main()
