"""Findings written by the results (issue 40): each sentence of README that states a finding about
a number is a template here, with the rule that picks its wording from ``results.json``.

A rerun on either CPU of the machine kind rewrites the numbers and, through these rules, the
words: an interval above zero says "higher", below "lower", across zero "no different"; a share
against its threshold says "most" or "fewer than half". Each block is rendered between markers
in README (:data:`CLAIMS`, ``<!-- claims:<name>:begin ... -->``), like the results tables, by
:func:`replicate.results.write_results_md`; the repository test checks that every block is the
render of the committed results.

The rules never read prose: they read the same keys the results tables do (notebook 05's
offline comparison and regret, notebook 06's per-step, whole-run and foothold tables, notebook
07's trends and outcomes).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

__all__ = [
    "CLAIMS",
    "FEET",
    "claims_markers",
    "join",
    "render_grip",
    "render_network",
    "render_offline",
    "render_safely",
    "render_study",
    "render_walks",
    "side",
    "sides_phrase",
]

FEET = ("ball", "flat", "soft")
_PLANNER = {"cnn": "the CNN", "oracle": "the exact oracle", "baseline": "the baseline"}
_MEASURES = {
    "max_abs_roll_deg": "max |roll| over the whole run",
    "max_abs_pitch_deg": "max |pitch| over the whole run",
    "max_abs_roll_deg_1m": "max |roll| over the first metre",
    "max_abs_pitch_deg_1m": "max |pitch| over the first metre",
}


def _capital(text: str) -> str:
    return text[:1].upper() + text[1:]


def side(low: float, high: float) -> str:
    """Where a 95 % interval lies: ``"below"`` zero, ``"above"`` zero, or ``"zero"`` (it holds
    zero, or is undefined: NaN, or None as JSON writes NaN)."""
    if low is None or high is None:
        return "zero"
    if high < 0:
        return "below"
    if low > 0:
        return "above"
    return "zero"


def join(items: Iterable[str]) -> str:
    """``a``, ``a and b``, ``a, b and c``."""
    items = list(items)
    if len(items) <= 1:
        return "".join(items)
    return ", ".join(items[:-1]) + " and " + items[-1]


def _feet(feet: Sequence[str]) -> str:
    return "every foot" if tuple(feet) == FEET else f"{join(feet)} feet"


def sides_phrase(
    sides: Mapping[str, str],
    words: Mapping[str, str],
    describe: Callable[[Sequence[str]], str] = _feet,
) -> str:
    """One clause per side that occurs, in the order below, above, zero: ``words[side]`` for the
    keys on that side (``describe`` names them), e.g. "lower for ball and soft feet (intervals
    below zero), no different for flat feet (the interval holds zero)"."""
    parts = []
    for where in ("below", "above", "zero"):
        keys = [k for k, s in sides.items() if s == where]
        if not keys:
            continue
        bracket = {
            "below": "below zero",
            "above": "above zero",
            "zero": "holding zero",
        }[where]
        many = "intervals" if len(keys) > 1 else "the interval"
        parts.append(f"{words[where]} for {describe(keys)} ({many} {bracket})")
    return "; ".join(parts)


def _pct(value: float) -> str:
    return f"{100 * value:.0f} %"


def _range_pct(values: Sequence[float]) -> str:
    lo, hi = min(values), max(values)
    return _pct(lo) if round(100 * lo) == round(100 * hi) else f"{100 * lo:.0f}-{_pct(hi)}"


# ----------------------------------------------------------------------------- notebook 05
def render_offline(results: Mapping[str, Any]) -> str:
    """The three planners offline: mean ``J_e`` at each planner's choice on the test patches."""
    offline = results["05_rmse_heatmap"]["offline"]
    patches = int(offline["cnn"][FEET[0]]["patches"])
    j_e = {f: {p: offline[p][f]["J_e_mean"] for p in ("cnn", "oracle", "baseline")} for f in FEET}
    lower = [f for f in FEET if j_e[f]["cnn"] < j_e[f]["baseline"]]
    higher = [f for f in FEET if f not in lower]

    def pair(f: str, a: str, b: str) -> str:
        return f"{f} {j_e[f][a]:.3f} against {j_e[f][b]:.3f}"

    parts = []
    if lower:
        pairs = "; ".join(pair(f, "cnn", "baseline") for f in lower)
        parts.append(
            f"lower on average than at the point-contact baseline's choice for {_feet(lower)} "
            f"({pairs})"
        )
    if higher:
        pairs = "; ".join(pair(f, "cnn", "baseline") for f in higher)
        parts.append(f"no lower than at the baseline's for {_feet(higher)} ({pairs})")
    text = (
        f"On {patches} held-out test patches the CNN planner puts the foot where the analytic "
        "contact cost `J_e` is " + "; ".join(parts) + "."
    )
    better = [f for f in FEET if j_e[f]["oracle"] < j_e[f]["cnn"]]
    not_better = [f for f in FEET if f not in better]
    if better:
        text += (
            f" The exact oracle (the same pipeline on the analytic cost) does better still for "
            f"{_feet(better)} ({'; '.join(pair(f, 'oracle', 'cnn') for f in better)})"
        )
        text += ";" if not_better else "."
    if not_better:
        text += (
            f" for {_feet(not_better)} the CNN's mean `J_e` is no higher than the oracle's "
            f"({'; '.join(pair(f, 'cnn', 'oracle') for f in not_better)}): the oracle minimises "
            "all of eq. 9 (its kinematic and distance terms too), not `J_e` alone, so it is not "
            "a bound on `J_e`."
        )
    text += (
        " These are means over the patches, without intervals; notebook 05's contrast table "
        "gives the share of the oracle's gain the CNN realises, with its interval."
    )
    return text + "\n"


def render_network(results: Mapping[str, Any]) -> str:
    """The network's test errors: unseen against trained feet, the feasibility border's share
    of the squared error (ours, the released model's, and the released model's reweighted to our
    infeasible share), the feasible cells' accuracy against the released model's, the regret."""
    network = results["05_rmse_heatmap"]["network"]
    test, unseen = network["test"], network["unseen"]
    d_rmse = unseen["rmse"] - test["rmse"]
    d_acc = unseen["accuracy"] - test["accuracy"]
    if abs(d_rmse) < 0.02 and abs(d_acc) <= 0.005:
        verdict = "as well as the trained ones"
    elif d_rmse > 0:
        size = "a little " if d_rmse <= 0.1 and abs(d_acc) <= 0.01 else ""
        verdict = f"{size}worse than the trained ones ({d_rmse:+.3f} class of RMSE)"
    else:
        verdict = f"better than the trained ones ({d_rmse:+.3f} class of RMSE)"
    text = (
        f"The 12 unseen feet score {verdict}: RMSE {unseen['rmse']:.3f} against "
        f"{test['rmse']:.3f}, accuracy {unseen['accuracy']:.3f} against {test['accuracy']:.3f}."
    )
    border = test["border_error_share"]
    released = network["released"]["border_error_share"]
    reweighted = network["released_reweighted"]["border_error_share"]
    text += (
        f" {_pct(border)} of the squared test error is at the feasibility border, an infeasible "
        f"cell predicted feasible or the reverse (`border_error_share`; the released model: "
        f"{_pct(released)} on its own test set, {_pct(reweighted)} reweighted to our "
        f"infeasible share, the like-for-like figure)."
    )
    ratio = test["feasible_accuracy"] / network["released"]["feasible_accuracy"]
    text += (
        f" On the feasible cells the network is exactly right {ratio:.2f} times as often as the "
        f"released model ({test['feasible_accuracy']:.3f} against "
        f"{network['released']['feasible_accuracy']:.3f}); it takes "
        f"{100 * test['infeasible_as_cheap']:.1f} % of the infeasible cells for cheap ones."
    )
    regret = network["regret"]
    zero = [regret[f]["zero-regret share"] for f in FEET]
    median = [regret[f]["median distance [m]"] for f in FEET]
    most = "most" if min(zero) > 0.5 else "fewer than half of the"
    text += (
        f" The foothold regret (the analytic cost at the network's choice minus the analytic "
        f"optimum) is zero on {most} test patches for every foot ({_range_pct(zero)})"
    )
    text += (
        ", and the median chosen cell is the optimum's."
        if max(median) == 0
        else f"; the median chosen cell lies {max(median) * 100:.0f} cm from the optimum's."
    )
    return text + "\n"


# ----------------------------------------------------------------------------- notebook 06
def _platform(results: Mapping[str, Any]) -> Mapping[str, Any]:
    return results["06_platform_runs"]["platform"]


def render_walks(results: Mapping[str, Any]) -> str:
    """What the walks found: each bullet from notebook 06's intervals (the per-step table, the
    whole-run and first-metre differences, the foothold table, the crossing counts)."""
    platform = _platform(results)
    steps = {(s["planner"], s["foot"], s["measure"]): s for s in platform["steps"]}
    moved = {(o["planner"], o["foot"]): o for o in platform["foothold_offsets"]}
    differences = {(r["planner"], r["foot"]): r for r in platform["differences"]}
    planners = [p for p in ("cnn", "oracle") if any(k[0] == p for k in steps)]

    def step_sides(planner: str, measure: str) -> dict[str, str]:
        return {
            f: side(steps[planner, f, measure]["low"], steps[planner, f, measure]["high"])
            for f in FEET
            if (planner, f, measure) in steps
        }

    bullets = []
    # 1. what the planners do: moved share, J_e at touchdown
    parts = []
    for planner in planners:
        shares = [moved[planner, f]["moved_share"] for f in FEET if (planner, f) in moved]
        j_e = sides_phrase(
            step_sides(planner, "j_e_touchdown"),
            {"below": "lower", "above": "higher", "zero": "no different"},
        )
        parts.append(
            f"{_capital(_PLANNER[planner])} moves {_range_pct(shares)} of the footholds by "
            f"over 3 cm (per foot), and its walking foot lands where the analytic cost `J_e` "
            f"is, against the baseline's, {j_e}."
        )
    bullets.append("**What the planners do.** " + " ".join(parts))
    # 2. tilt: whole run and first metre, and the tilt residual per stance
    parts = []
    for planner in planners:
        sides = {}
        for f in FEET:
            row = differences.get((planner, f))
            if row is None:
                continue
            for key, value in row.items():
                if key.endswith("_difference_ci95"):
                    measure = key.removesuffix("_difference_ci95")
                    sides[(f, measure)] = side(*value)
        off_zero = {k: s for k, s in sides.items() if s != "zero"}
        if not off_zero:
            parts.append(
                f"{_capital(_PLANNER[planner])} minus the baseline in max |roll| and |pitch| "
                "holds zero for every foot, over the whole run and over the first metre (every "
                "interval)"
            )
        else:
            listed = [
                f"{'more' if where == 'above' else 'less'} with {f} feet in "
                f"{_MEASURES.get(measure, measure)}"
                for (f, measure), where in sorted(off_zero.items())
            ]
            parts.append(
                f"{_capital(_PLANNER[planner])} tilts the base as the baseline does (intervals "
                f"holding zero) but {join(listed)}"
            )
            raised = sorted({f for (f, _), s in off_zero.items() if s == "above"})
            for f in raised:
                change = moved[planner, f]["height_change_m"]
                parts[-1] += (
                    f" (its {f}-foot footholds lie {abs(change) * 100:.1f} cm "
                    f"{'higher' if change > 0 else 'lower'} than the nominals on average)"
                )
    residual = {
        (planner, f): s
        for planner in planners
        for f, s in step_sides(planner, "tilt_residual_deg").items()
    }
    residual_words = (
        "the tilt residual per stance holds zero for both planners and every foot"
        if set(residual.values()) <= {"zero"}
        else "the tilt residual per stance differs from the baseline's for "
        + join(f"{_PLANNER[p]} with {f} feet" for (p, f), s in residual.items() if s != "zero")
    )
    bullets.append("**Tilt.** " + ". ".join(parts) + f". {_capital(residual_words)}.")
    # 3. slip
    slip = {
        (planner, f): s for planner in planners for f, s in step_sides(planner, "slip_m").items()
    }
    groups = {
        where: [f"{_PLANNER[p]}'s {f}-foot stances" for (p, f), s in slip.items() if s == where]
        for where in ("below", "above", "zero")
    }
    words = []
    if groups["below"]:
        words.append(f"{join(groups['below'])} slip less than the baseline's (below zero)")
    if groups["above"]:
        words.append(f"{join(groups['above'])} more (above zero)")
    if groups["zero"]:
        words.append(f"{join(groups['zero'])} no differently (holding zero)")
    bullets.append("**Slip.** " + _capital("; ".join(words)) + ".")
    # 4. crossing
    failed = [
        (row["planner"], row["foot"], row["falls"], row["stuck"])
        for row in platform["summary"]
        if row["falls"] + row["stuck"]
    ]
    runs = sum(row["runs"] for row in platform["summary"])
    if not failed:
        bullets.append(f"**Crossing.** Every one of the {runs} runs crosses the platform.")
    else:
        listed = join(
            f"{_PLANNER[p]} with {f} feet: "
            + join([f"{falls} fell"] * bool(falls) + [f"{stuck} stuck"] * bool(stuck))
            for p, f, falls, stuck in failed
        )
        total = sum(falls + stuck for _, _, falls, stuck in failed)
        bullets.append(
            f"**Crossing.** {runs - total} of {runs} runs cross the platform ({listed})."
        )
    cnn_j_e = step_sides("cnn", "j_e_touchdown")
    cnn_tilt = {
        side(*value)
        for (planner, _), row in differences.items()
        if planner == "cnn"
        for key, value in row.items()
        if key.endswith("_difference_ci95")
    }
    lower = [f for f, where in cnn_j_e.items() if where == "below"]
    verdict = (
        f"In this simulation, on this platform, the CNN's foot-shape-aware footholds lower the "
        f"cost model's contact cost at touchdown for {_feet(lower) if lower else 'no foot'}"
    )
    verdict += (
        " and leave the measured tilt as the baseline's (every interval holds zero)."
        if cnn_tilt <= {"zero"}
        else "; the measured tilt differs from the baseline's where the tilt bullet says."
    )
    return "\n".join(f"- {b}" for b in bullets) + "\n\n" + verdict + "\n"


# ----------------------------------------------------------------------------- notebook 07
def render_study(results: Mapping[str, Any]) -> str:
    """What the alpha_d study shows: the trends' sides per measure, foot and planner, and the
    crossing shares at the low and the high end."""
    study = results["07_alpha_d_study"]["study"]
    trend = {(r["foot"], r["planner"], r["measure"]): r for r in study["trend_per_doubling"]}
    planners = sorted({p for _, p, _ in trend}, key=["cnn", "oracle"].index)

    def arms(measure: str) -> dict[str, str]:
        return {
            f"{f}|{p}": side(trend[f, p, measure]["low"], trend[f, p, measure]["high"])
            for f in FEET
            for p in planners
            if (f, p, measure) in trend
        }

    def describe(keys: Sequence[str]) -> str:
        if len(keys) == len(FEET) * len(planners):
            return "every foot and both planners"
        return join(f"{_PLANNER[k.split('|')[1]]} with {k.split('|')[0]} feet" for k in keys)

    stale = (
        "They were walked by an earlier version of the simulation (the block says *stale*), "
        "with the older network of `figures/study/network`; `make study` reruns them. "
        if study.get("drawn_stale")
        else ""
    )
    text = (
        f"What the committed walks show ({study['walks']} of {study['walks_planned']} walks). "
        + stale
        + "Per doubling of alpha_d, `J_e` at touchdown changes: "
        + sides_phrase(arms("step_j_e_touchdown"), _TREND, describe)
        + ". The share of footholds moved more than 3 cm: "
        + sides_phrase(arms("step_moved_share"), _TREND, describe)
        + ". Max |roll|: "
        + sides_phrase(arms("max_abs_roll_deg"), _TREND, describe)
        + ". Speed: "
        + sides_phrase(arms("mean_speed_mps"), _TREND, describe)
        + "."
    )
    summary = [a for a in study["summary"] if a["planner"] != "baseline"]
    low = [a for a in summary if a["alpha_d"] <= 10]
    poor: dict[tuple[str, str], list[str]] = {}
    for a in low:
        if a["crossed"] < 0.5 * a["runs"]:
            poor.setdefault((a["planner"], a["foot"]), []).append(f"{a['alpha_d']:g}")
    if poor:
        text += (
            " At alpha_d 10 and below, fewer than half of the runs cross for "
            + join(
                f"{_PLANNER[p]} with {f} feet (alpha_d {', '.join(values)})"
                for (p, f), values in poor.items()
            )
            + " (they fall or get stuck: notebook 07's outcomes)."
        )
    high = [a for a in summary if a["alpha_d"] >= 35]
    short = [a for a in high if a["crossed"] < 0.9 * a["runs"]]
    text += " From alpha_d 35 up, " + (
        "every arm crosses in at least 90 % of its runs."
        if not short
        else "every arm crosses in at least 90 % of its runs but "
        + join(
            f"{_PLANNER[a['planner']]} with {a['foot']} feet at {a['alpha_d']:g} "
            f"({a['crossed']} of {a['runs']})"
            for a in short
        )
        + "."
    )
    text += (
        " A slope is one number over a curve that bends (notebook 07's figure), not a claim "
        "that the change is linear in log alpha_d."
    )
    return text + "\n"


_TREND = {"above": "up", "below": "down", "zero": "no trend"}


# ----------------------------------------------------------------------------- notebook 08
_GRIP_WORDS = {
    "below": "lower",
    "above": "higher",
    "zero": "no different",
}


def _defined(low: Any, high: Any) -> bool:
    return low is not None and high is not None and low == low and high == high


def render_grip(results: Mapping[str, Any]) -> str:
    """What the grip bench and the grip study show: the analytic checks per engine, per engine
    and mu the feet whose slide ratio falls (rho below zero), rises or shows no relation with
    J_e, and at each low mu per measure the planners' differences to the baseline. An interval
    that is undefined (too few cells or runs) is counted, not read as holding zero."""
    grip = results["08_grip"]
    checks, survey, study = grip["checks"], grip["survey"], grip["study"]
    engines = checks["by_engine"]
    failed = sorted({f"{r['foot']} ({r['case']})" for r in checks["failed"]})
    text = (
        "The grip bench passes "
        + join(f"{v['passed']} of {v['checks']} analytic checks in {k}" for k, v in engines.items())
        + (f" (failing: {join(failed)})" if failed else "")
        + f"; the engines agree within 10 % on {checks['cases_agreeing']} of {checks['cases']} "
        "cases."
    )
    rows = [r for r in survey["correlations"] if r["cost"] == "j_e" and r["grip"] == "slide_ratio"]
    undefined = sum(not _defined(r["rho_low"], r["rho_high"]) for r in rows)
    text += (
        f" J_e against the slide ratio ({survey['cells_per_foot']} cells per foot, Spearman's "
        "rho, 95 % bootstrap interval; the premise predicts rho below zero):"
    )
    words = {"below": "falls with J_e", "above": "rises with J_e", "zero": "no relation"}
    for engine, mu in sorted({(r["engine"], r["mu"]) for r in rows}):
        sides = {
            r["foot"]: side(r["rho_low"], r["rho_high"])
            for r in rows
            if (r["engine"], r["mu"]) == (engine, mu) and _defined(r["rho_low"], r["rho_high"])
        }
        if sides:
            text += f" {engine} at mu {mu:g}: " + sides_phrase(sides, words, join) + "."
    if undefined:
        text += (
            f" {undefined} of {len(rows)} foot, engine and mu cases have too few cells for an "
            "interval."
        )
    text += f" The grip study: {study['walks']} of {study['walks_planned']} walks committed."
    differences = study["differences"]
    measures = {
        "max_abs_roll_deg": "max |roll|",
        "step_slip_m": "mean stance slip",
        "fell_share": "the share that fell",
    }
    unknown = 0
    for mu in sorted({d["friction"] for d in differences if d["friction"] < 0.8}):
        for measure, name in measures.items():
            arms = [d for d in differences if d["friction"] == mu and d["measure"] == measure]
            unknown += sum(not _defined(d["low"], d["high"]) for d in arms)
            sides = {
                f"{d['planner']}|{d['foot']}": side(d["low"], d["high"])
                for d in arms
                if _defined(d["low"], d["high"])
            }
            if not sides:
                continue

            def describe(keys: Sequence[str]) -> str:
                return join(
                    f"{_PLANNER[k.split('|')[0]]} with {k.split('|')[1]} feet" for k in keys
                )

            text += (
                f" At mu {mu:g}, {name} against the baseline: "
                + sides_phrase(sides, _GRIP_WORDS, describe)
                + "."
            )
    if unknown:
        text += (
            f" {unknown} planner, foot and measure cases at mu below 0.8 have too few runs for an "
            "interval."
        )
    return text + "\n"


def render_safely(render: Callable[[Mapping[str, Any]], str], results: Mapping[str, Any]) -> str:
    """``render(results)``, or a line naming the key the results lack (a notebook's conclusion
    cell and README's block say what did not run instead of failing)."""
    try:
        return render(results)
    except KeyError as err:
        return f"Not run: the results lack {err}.\n"
    except (TypeError, ValueError) as err:  # an undefined number where a rule needs one
        return f"Not written: the results hold an undefined number ({err}).\n"


def claims_markers(name: str, source: str) -> tuple[str, str]:
    """The README markers of claim block ``name`` generated from ``source``."""
    return (
        f"<!-- claims:{name}:begin (generated from {source}; do not edit) -->",
        f"<!-- claims:{name}:end -->",
    )


#: profile -> claim blocks: name -> render(results). The ``default`` profile's from
#: ``figures/default/results.json``, the ``study`` profile's from ``figures/study/``.
CLAIMS: dict[str, dict[str, Callable[[Mapping[str, Any]], str]]] = {
    "default": {
        "network": render_network,
        "offline": render_offline,
        "walks": render_walks,
    },
    "study": {"study": render_study},
    "grip": {"grip": render_grip},
}
