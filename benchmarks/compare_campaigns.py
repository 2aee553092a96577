"""Paired comparison of one method's runs in two campaign folders (same encounters, seeds).

    python benchmarks/compare_campaigns.py A_DIR B_DIR [--method risk-mpc] [--fault KIND]

Both folders must have flown the same encounters with the same seeds (e.g. one
loop setting changed through ``campaign_variant.py`` or ``frozen_reports.py``).
For each event (collision, NMAC, loss of well clear, alert) prints how many
encounters have it in A, in B, only in A, only in B, and the two-sided exact
sign test on the discordant pairs; with ``--fault``, only the runs that drew it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from muas.simulation.table3 import sign_test_p

EVENTS = {
    "collision": "collision",
    "nmac": "nmac",
    "lowc": "lowc_suas",
    "alert": "alert_time_s",
}


def flags(runs: pd.DataFrame, column: str) -> pd.Series:
    if column == "alert_time_s":
        return runs[column].notna()
    return runs[column].astype(bool)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=Path)
    parser.add_argument("b", type=Path)
    parser.add_argument("--method", default="risk-mpc")
    parser.add_argument("--fault")
    args = parser.parse_args()
    runs = {}
    for name, folder in (("a", args.a), ("b", args.b)):
        frame = pd.read_parquet(folder / "runs.parquet")
        frame = frame[(frame["method"] == args.method) & frame["error"].isna()]
        if args.fault:
            frame = frame[frame["fault"] == args.fault]
        runs[name] = frame.set_index(["encounter", "noise"])
    common = runs["a"].index.intersection(runs["b"].index)
    a, b = runs["a"].loc[common], runs["b"].loc[common]
    if "seed" in a and not (a["seed"] == b["seed"]).all():
        raise SystemExit("the folders' runs have different seeds: not paired")
    print(f"{args.method}: {len(common)} paired runs ({args.a.name} = A, {args.b.name} = B)")
    print("| event | A | B | only A | only B | sign test p |")
    print("|---|---|---|---|---|---|")
    for event, column in EVENTS.items():
        fa, fb = flags(a, column), flags(b, column)
        only_a, only_b = int((fa & ~fb).sum()), int((~fa & fb).sum())
        print(
            f"| {event} | {int(fa.sum())} | {int(fb.sum())} | {only_a} | {only_b} "
            f"| {sign_test_p(only_a, only_b):.3g} |"
        )
    deviation = "max_deviation_m"
    if deviation in a:
        mean_a, mean_b = a[deviation].mean(), b[deviation].mean()
        print(f"mean largest deviation: A {mean_a:.1f} m, B {mean_b:.1f} m")


if __name__ == "__main__":
    main()
