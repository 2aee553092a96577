"""The detect-and-avoid table of a campaign (SPEC §9): per (noise, method) cell.

From ``runs.parquet`` rows (one per run, with the events of
:func:`muas.simulation.run.event_metrics`):

* rates (collision, NMAC, loss of well clear, alert, nuisance alert) in percent
  with exact Clopper–Pearson 95 % intervals over the cell's completed runs;
* risk ratios P(event | method) / P(event | ``none``) over the encounters both
  completed at the same noise level, with a 95 % *paired bootstrap* percentile
  interval: encounters are resampled with replacement (:data:`BOOTSTRAP_RESAMPLES`
  times, a fixed seed), each resample keeping both runs of an encounter
  together; the ratio of the resampled event counts is taken, x/0 as +inf and
  0/0 left out; when the method had no event at all (the bootstrap would give
  [0, 0]) the upper end is the Clopper–Pearson upper bound of its rate over
  the rate of ``none``;
* the nuisance-alert rate: alerts among the encounters whose ``none`` run had
  no NMAC;
* from the ``none`` runs, the Brier score and a reliability table of the in-loop
  P_total of every assessment against whether the unmitigated encounter came
  within D_s (3-D, continuously) over the window that assessment covers;
* with faults (``--faults``), the same rates per fault kind (:func:`daa_fault_table`,
  ``daa_faults.csv``): how much safety each fault costs.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd
from scipy.stats import binomtest

from muas.errors import MuasInputError
from muas.simulation.faults import FAULT_KINDS, NO_FAULT
from muas.simulation.metrics import WellClear

BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 20240613
"""Fixed: the same runs give the same intervals."""
RELIABILITY_BINS = np.linspace(0.0, 1.0, 11)
"""P_total bins of the reliability table: [0, 0.1), …, [0.9, 1.0]."""

DAA_COLUMNS = (
    "noise",
    "method",
    "n",
    "collision_pct",
    "nmac_pct",
    "lowc_pct",
    "risk_ratio_nmac",
    "risk_ratio_nmac_lo",
    "risk_ratio_nmac_hi",
    "risk_ratio_lowc",
    "alert_pct",
    "nuisance_alert_pct",
    "median_alert_lead_s",
    "mean_deviation_m",
    "max_slack_m",
    "failed_runs",
)
"""SPEC §9's columns, first; more follow (:func:`daa_table`)."""


def lowc_column(well_clear: WellClear) -> str:
    """The runs column of a well-clear definition (``lowc_suas``, ``lowc_do365``, ...)."""
    return "lowc_" + well_clear.replace("-", "_")


def clopper_pearson(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper–Pearson) interval of a binomial proportion, in [0, 1]; NaNs if n = 0."""
    if n == 0:
        return math.nan, math.nan
    interval = binomtest(successes, n).proportion_ci(confidence, method="exact")
    return float(interval.low), float(interval.high)


def paired_risk_ratio(
    method_events: np.ndarray,
    none_events: np.ndarray,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    confidence: float = 0.95,
) -> tuple[float, float, float]:
    """Risk ratio Σ method / Σ none over paired encounters (n,) bool, and its paired
    bootstrap percentile interval. NaNs when ``none`` never had the event."""
    a = np.asarray(method_events, dtype=float)
    b = np.asarray(none_events, dtype=float)
    n = len(a)
    if n == 0 or b.sum() == 0:
        return math.nan, math.nan, math.nan
    ratio = float(a.sum() / b.sum())
    if a.sum() == 0:
        # Every resample has no event either: the bootstrap would say [0, 0]. The upper
        # end is then the exact (Clopper–Pearson) upper bound of the method's rate over
        # the observed rate of ``none``.
        upper = clopper_pearson(0, n, confidence)[1]
        return 0.0, 0.0, float(upper / (b.sum() / n))
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, n, size=(resamples, n))
    top, bottom = a[picks].sum(axis=1), b[picks].sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = np.where(bottom > 0, top / np.where(bottom > 0, bottom, 1.0), np.inf)
    ratios = ratios[(bottom > 0) | (top > 0)]  # 0/0: no information, left out
    tail = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(ratios, [tail, 1.0 - tail], method="inverted_cdf")
    return ratio, float(lo), float(hi)


def _flag(frame: pd.DataFrame, column: str) -> pd.Series:
    return frame[column].fillna(False).astype(bool)


def _rate(events: pd.Series) -> tuple[float, float, float]:
    n, k = len(events), int(events.sum())
    lo, hi = clopper_pearson(k, n)
    return (100.0 * k / n if n else math.nan), 100.0 * lo, 100.0 * hi


def none_method(runs: pd.DataFrame) -> str | None:
    """The first flown method whose base is ``none`` (``none``, ``none:cv``, ...)."""
    for name in dict.fromkeys(runs["method"]):
        if str(name).partition(":")[0] == "none":
            return str(name)
    return None


def daa_table(
    runs: pd.DataFrame, well_clear: WellClear = "suas", require_none: bool = False
) -> pd.DataFrame:
    """One row per (noise, method) with :data:`DAA_COLUMNS` first (see the module docstring).

    Also: ``*_lo_pct`` / ``*_hi_pct`` intervals of each rate, ``risk_ratio_lowc_lo`` /
    ``_hi``, ``paired_n`` (encounters both the method and ``none`` completed),
    ``nuisance_n``, ``mean_extra_distance_m``, ``slack_runs`` and ``well_clear``.

    Raises:
        MuasInputError: ``require_none`` and a noise level has no completed ``none`` run.
    """
    lowc = lowc_column(well_clear)
    reference = none_method(runs)
    ok_all = runs[runs["error"].isna()]
    order = list(dict.fromkeys(runs["method"]))
    rows: list[dict[str, Any]] = []
    for noise, at_noise in runs.groupby("noise", sort=True):
        ok_noise = ok_all[ok_all["noise"] == noise]
        # No ``none``: an empty reference, so every ratio is NaN.
        base = ok_noise[ok_noise["method"] == reference].set_index("encounter")
        if require_none and base.empty:
            raise MuasInputError(
                f"risk ratios at σ = {float(noise):g} m need completed runs of none; "  # type: ignore[arg-type]
                "there are none"
            )
        for method in order:
            cell = at_noise[at_noise["method"] == method]
            if cell.empty:
                continue
            ok = cell[cell["error"].isna()].set_index("encounter")
            n = len(ok)
            row: dict[str, Any] = {"noise": float(noise), "method": method, "n": n}  # type: ignore[arg-type]
            for key, column in (("collision", "collision"), ("nmac", "nmac"), ("lowc", lowc)):
                pct, lo, hi = _rate(_flag(ok, column))
                row[f"{key}_pct"], row[f"{key}_lo_pct"], row[f"{key}_hi_pct"] = pct, lo, hi
            alerted = ok["alert_time_s"].notna()
            row["alert_pct"], row["alert_lo_pct"], row["alert_hi_pct"] = _rate(alerted)
            paired = ok.index.intersection(base.index)
            for key, column in (("nmac", "nmac"), ("lowc", lowc)):
                ratio = paired_risk_ratio(
                    _flag(ok.loc[paired], column).to_numpy(),
                    _flag(base.loc[paired], column).to_numpy(),
                )
                (
                    row[f"risk_ratio_{key}"],
                    row[f"risk_ratio_{key}_lo"],
                    row[f"risk_ratio_{key}_hi"],
                ) = ratio
            quiet = paired[~_flag(base.loc[paired], "nmac").to_numpy()]
            pct, lo, hi = _rate(alerted.loc[quiet])
            row["nuisance_alert_pct"], row["nuisance_alert_lo_pct"] = pct, lo
            row["nuisance_alert_hi_pct"], row["nuisance_n"] = hi, len(quiet)
            lead = pd.to_numeric(ok["alert_lead_s"], errors="coerce").dropna()
            row["median_alert_lead_s"] = float(lead.median()) if len(lead) else math.nan
            row["mean_deviation_m"] = float(ok["max_deviation_m"].mean()) if n else math.nan
            row["mean_extra_distance_m"] = float(ok["extra_distance_m"].mean()) if n else math.nan
            slack = pd.to_numeric(ok["max_slack_m"], errors="coerce")
            row["max_slack_m"] = float(slack.max()) if n else math.nan
            row["slack_runs"] = int((pd.to_numeric(ok["slack_steps"]) > 0).sum()) if n else 0
            row["failed_runs"] = int(len(cell) - n)
            row["paired_n"] = len(paired)
            row["well_clear"] = well_clear
            rows.append(row)
    table = pd.DataFrame(rows)
    columns = list(DAA_COLUMNS) + [c for c in table.columns if c not in DAA_COLUMNS]
    return table[columns]


FAULT_COLUMNS = (
    "noise",
    "method",
    "fault",
    "n",
    "collision_pct",
    "nmac_pct",
    "lowc_pct",
    "failed_runs",
)
"""The first columns of daa_faults.csv; intervals and counts follow."""


def daa_fault_table(runs: pd.DataFrame, well_clear: WellClear = "suas") -> pd.DataFrame:
    """One row per (noise, method, fault kind) of a faulted campaign: ``n`` completed runs,
    collision / NMAC / LoWC / alert rates in % with Clopper–Pearson 95 % intervals, the
    failed runs, and the means per run of ``missing_measurements``,
    ``rejected_measurements``, ``repeated_measurements``, ``track_restarts`` and
    ``nonfinite_forecasts``. ``fault``
    ``none`` is the runs that drew no fault (the same campaign's baseline). Empty when
    the runs have no ``fault`` column (no faults)."""
    if "fault" not in runs:
        return pd.DataFrame(columns=list(FAULT_COLUMNS))
    lowc = lowc_column(well_clear)
    kinds = [NO_FAULT, *FAULT_KINDS]
    order = list(dict.fromkeys(runs["method"]))
    rows: list[dict[str, Any]] = []
    for noise, at_noise in runs.groupby("noise", sort=True):
        for method in order:
            of_method = at_noise[at_noise["method"] == method]
            for kind in kinds:
                cell = of_method[of_method["fault"] == kind]
                if cell.empty:
                    continue
                ok = cell[cell["error"].isna()]
                row: dict[str, Any] = {
                    "noise": float(noise),  # type: ignore[arg-type]
                    "method": method,
                    "fault": kind,
                    "n": len(ok),
                }
                for key, column in (("collision", "collision"), ("nmac", "nmac"), ("lowc", lowc)):
                    pct, lo, hi = _rate(_flag(ok, column))
                    row[f"{key}_pct"], row[f"{key}_lo_pct"], row[f"{key}_hi_pct"] = pct, lo, hi
                row["failed_runs"] = int(len(cell) - len(ok))
                pct, lo, hi = _rate(ok["alert_time_s"].notna())
                row["alert_pct"], row["alert_lo_pct"], row["alert_hi_pct"] = pct, lo, hi
                for column in (
                    "missing_measurements",
                    "rejected_measurements",
                    "repeated_measurements",
                    "track_restarts",
                    "nonfinite_forecasts",
                ):
                    values = pd.to_numeric(ok.get(column), errors="coerce")
                    row[f"mean_{column}"] = float(values.mean()) if len(ok) else math.nan
                row["well_clear"] = well_clear
                rows.append(row)
    table = pd.DataFrame(rows)
    if table.empty:
        return pd.DataFrame(columns=list(FAULT_COLUMNS))
    columns = list(FAULT_COLUMNS) + [c for c in table.columns if c not in FAULT_COLUMNS]
    return table[columns]


def daa_fault_markdown(table: pd.DataFrame) -> str:
    """The per-fault section of daa.md (empty without faults)."""
    if table.empty:
        return ""
    lines = [
        "",
        "## Per fault (`--faults`)",
        "",
        "Rates in % with Clopper–Pearson 95 % intervals over the runs that drew each fault "
        "(`none`: the runs that drew none). Means per run of the intruder measurements "
        "missing, rejected by the innovation gate and set aside as frozen repeats, and of the "
        "non-finite forecasts.",
        "",
        "| σ (m) | method | fault | n | collision % | NMAC % | LoWC % | alert % | missing "
        "| rejected | repeated | non-finite forecasts | failed |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in table.to_dict("records"):
        rate = {
            key: _interval(r[f"{key}_pct"], r[f"{key}_lo_pct"], r[f"{key}_hi_pct"])
            for key in ("collision", "nmac", "lowc", "alert")
        }
        lines.append(
            f"| {r['noise']:g} | {r['method']} | {r['fault']} | {r['n']} | {rate['collision']} "
            f"| {rate['nmac']} | {rate['lowc']} | {rate['alert']} "
            f"| {r['mean_missing_measurements']:.1f} | {r['mean_rejected_measurements']:.1f} "
            f"| {r.get('mean_repeated_measurements', math.nan):.1f} "
            f"| {r['mean_nonfinite_forecasts']:.1f} | {r['failed_runs']} |"
        )
    return "\n".join(lines) + "\n"


def risk_ratio_convergence(
    runs: pd.DataFrame, well_clear: WellClear = "suas", points: int = 20
) -> pd.DataFrame:
    """Each risk ratio against the number of paired encounters (the first n by index),
    with its bootstrap interval: columns ``noise, method, event, encounters, ratio, lo, hi``."""
    reference = none_method(runs)
    columns = ["noise", "method", "event", "encounters", "ratio", "lo", "hi"]
    if reference is None:
        return pd.DataFrame(columns=columns)
    ok = runs[runs["error"].isna()]
    rows = []
    for noise, group in ok.groupby("noise", sort=True):
        for event, column in (("nmac", "nmac"), ("lowc", lowc_column(well_clear))):
            wide = group.pivot_table(
                index="index", columns="method", values=column, aggfunc="first"
            )
            if reference not in wide:
                continue
            for method in dict.fromkeys(runs["method"]):
                if method == reference or method not in wide:
                    continue
                both = wide[[method, reference]].dropna().astype(bool).sort_index()
                total = len(both)
                if total == 0:
                    continue
                sizes = sorted({max(1, round(total * (k + 1) / points)) for k in range(points)})
                for size in sizes:
                    head = both.iloc[:size]
                    ratio, lo, hi = paired_risk_ratio(
                        head[method].to_numpy(), head[reference].to_numpy()
                    )
                    rows.append([float(noise), method, event, size, ratio, lo, hi])  # type: ignore[arg-type]
    return pd.DataFrame(rows, columns=columns)


def _assessments(none_runs: pd.DataFrame, column: str) -> tuple[np.ndarray, np.ndarray]:
    p, distance = [], []
    for values, separations in zip(none_runs["assessment_p_total"], none_runs[column], strict=True):
        if values is None or (isinstance(values, float) and math.isnan(values)):
            continue
        p.append(np.asarray(values, dtype=float))
        distance.append(np.asarray(separations, dtype=float))
    if not p:
        return np.zeros(0), np.zeros(0)
    return np.concatenate(p), np.concatenate(distance)


def risk_reliability(runs: pd.DataFrame, separation_m: float) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Brier scores and reliability table of the in-loop P_total of the ``none`` runs.

    The outcome of an assessment at time t is whether the 3-D separation fell below
    ``separation_m`` (D_s) within (t, t + k steps] (``assessment_min_separation_m``);
    ``brier_reach`` uses the cones' whole reach (k − 1 + Tc steps).

    Returns:
        ``(scores, reliability)``: per noise ``noise, assessments, base_rate, brier,
        brier_reference, brier_skill, brier_reach``; per noise and P_total bin
        ``noise, bin_lo, bin_hi, assessments, mean_p_total, observed, observed_lo,
        observed_hi``.
    """
    reference = none_method(runs)
    scores: list[dict[str, Any]] = []
    bins: list[dict[str, Any]] = []
    if reference is None or "assessment_p_total" not in runs:
        return pd.DataFrame(scores), pd.DataFrame(bins)
    ok = runs[runs["error"].isna() & (runs["method"] == reference)]
    for noise, group in ok.groupby("noise", sort=True):
        p, distance = _assessments(group, "assessment_min_separation_m")
        _, reach = _assessments(group, "assessment_min_separation_reach_m")
        if len(p) == 0:
            continue
        outcome = (distance < separation_m).astype(float)
        base_rate = float(outcome.mean())
        brier = float(np.mean((p - outcome) ** 2))
        reference_brier = base_rate * (1 - base_rate)
        scores.append(
            {
                "noise": float(noise),  # type: ignore[arg-type]
                "assessments": len(p),
                "base_rate": base_rate,
                "mean_p_total": float(p.mean()),
                "brier": brier,
                "brier_reference": reference_brier,
                "brier_skill": 1 - brier / reference_brier if reference_brier > 0 else math.nan,
                "brier_reach": float(np.mean((p - (reach < separation_m)) ** 2)),
            }
        )
        which = np.clip(np.digitize(p, RELIABILITY_BINS) - 1, 0, len(RELIABILITY_BINS) - 2)
        for k in range(len(RELIABILITY_BINS) - 1):
            chosen = which == k
            count = int(chosen.sum())
            hits = int(outcome[chosen].sum())
            lo, hi = clopper_pearson(hits, count)
            bins.append(
                {
                    "noise": float(noise),  # type: ignore[arg-type]
                    "bin_lo": float(RELIABILITY_BINS[k]),
                    "bin_hi": float(RELIABILITY_BINS[k + 1]),
                    "assessments": count,
                    "mean_p_total": float(p[chosen].mean()) if count else math.nan,
                    "observed": hits / count if count else math.nan,
                    "observed_lo": lo,
                    "observed_hi": hi,
                }
            )
    return pd.DataFrame(scores), pd.DataFrame(bins)


def _interval(value: float, lo: float, hi: float, digits: int = 1) -> str:
    if not math.isfinite(value):
        return "–"
    return f"{value:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def daa_markdown(
    table: pd.DataFrame,
    scores: pd.DataFrame,
    reliability: pd.DataFrame,
    suite: str,
    notes: tuple[str, ...] = (),
) -> str:
    """daa.md: the DAA table with its intervals, the risk's reliability, the methods."""
    well_clear = str(table["well_clear"].iloc[0]) if len(table) else "suas"
    lines = [
        f"# Detect-and-avoid table (suite `{suite}`, well clear `{well_clear}`)",
        "",
        "Rates in % with exact Clopper–Pearson 95 % intervals; risk ratios against `none` over "
        "the same encounters with paired-bootstrap 95 % percentile intervals "
        f"({BOOTSTRAP_RESAMPLES} resamples, seed {BOOTSTRAP_SEED}). Separation is measured "
        "continuously (segment to segment). SPEC §9.",
        "",
        *[f"- {note}" for note in notes],
        "",
        "| σ (m) | method | n | collision % | NMAC % | LoWC % | RR NMAC | RR LoWC | alert % "
        "| nuisance alert % | median lead (s) | mean max dev. (m) | max slack (m) | failed |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in table.to_dict("records"):
        rate = {
            key: _interval(r[f"{key}_pct"], r[f"{key}_lo_pct"], r[f"{key}_hi_pct"])
            for key in ("collision", "nmac", "lowc", "alert", "nuisance_alert")
        }
        ratio = {
            key: _interval(
                r[f"risk_ratio_{key}"], r[f"risk_ratio_{key}_lo"], r[f"risk_ratio_{key}_hi"], 2
            )
            for key in ("nmac", "lowc")
        }
        lines.append(
            f"| {r['noise']:g} | {r['method']} | {r['n']} | {rate['collision']} | {rate['nmac']} "
            f"| {rate['lowc']} | {ratio['nmac']} | {ratio['lowc']} | {rate['alert']} "
            f"| {rate['nuisance_alert']} (of {r['nuisance_n']}) "
            f"| {r['median_alert_lead_s']:.1f} | {r['mean_deviation_m']:.1f} "
            f"| {r['max_slack_m']:.2f} | {r['failed_runs']} |"
        )
    if len(scores):
        lines += [
            "",
            "## Does the in-loop risk carry information? (`none` runs)",
            "",
            "Each assessment's P_total against whether the unmitigated encounter came within "
            "D_s (3-D, continuously) in the next k predictor steps. Brier reference: always "
            "predicting the base rate. (Table 3's mean P_c column is this P_total's P_c; it is "
            "not comparable with the paper's, whose encounters and noise differ.)",
            "",
            "| σ (m) | assessments | base rate | mean P_total | Brier | reference | skill "
            "| Brier (cones' reach) |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for sc in scores.to_dict("records"):
            lines.append(
                f"| {sc['noise']:g} | {sc['assessments']} | {sc['base_rate']:.3f} "
                f"| {sc['mean_p_total']:.3f} | {sc['brier']:.3f} | {sc['brier_reference']:.3f} "
                f"| {sc['brier_skill']:.2f} | {sc['brier_reach']:.3f} |"
            )
        lines += [
            "",
            "| σ (m) | P_total bin | assessments | mean P_total | observed [95 %] |",
            "|---|---|---|---|---|",
        ]
        for b in reliability.to_dict("records"):
            if b["assessments"]:
                lines.append(
                    f"| {b['noise']:g} | {b['bin_lo']:.1f}–{b['bin_hi']:.1f} | {b['assessments']} "
                    f"| {b['mean_p_total']:.3f} "
                    f"| {_interval(b['observed'], b['observed_lo'], b['observed_hi'], 3)} |"
                )
    return "\n".join(lines) + "\n"


__all__ = [
    "BOOTSTRAP_RESAMPLES",
    "BOOTSTRAP_SEED",
    "DAA_COLUMNS",
    "FAULT_COLUMNS",
    "clopper_pearson",
    "daa_fault_markdown",
    "daa_fault_table",
    "daa_markdown",
    "daa_table",
    "lowc_column",
    "none_method",
    "paired_risk_ratio",
    "risk_ratio_convergence",
    "risk_reliability",
]
