"""Notebook 05's findings: the offline planner comparison and the network's test metrics."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from replicate.claims.words import FEET, feet_phrase, pct, range_pct

__all__ = [
    "render_network",
    "render_offline",
]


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
            "lower on average than at the point-contact baseline's choice for "
            f"{feet_phrase(lower)} ({pairs})"
        )
    if higher:
        pairs = "; ".join(pair(f, "cnn", "baseline") for f in higher)
        parts.append(f"no lower than at the baseline's for {feet_phrase(higher)} ({pairs})")
    text = (
        f"On {patches} held-out test patches the CNN planner puts the foot where the analytic "
        "contact cost `J_e` is " + "; ".join(parts) + "."
    )
    better = [f for f in FEET if j_e[f]["oracle"] < j_e[f]["cnn"]]
    not_better = [f for f in FEET if f not in better]
    if better:
        text += (
            f" The exact oracle (the same pipeline on the analytic cost) does better still for "
            f"{feet_phrase(better)} ({'; '.join(pair(f, 'oracle', 'cnn') for f in better)})"
        )
        text += ";" if not_better else "."
    if not_better:
        text += (
            f" for {feet_phrase(not_better)} the CNN's mean `J_e` is no higher than the oracle's "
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
        f" {pct(border)} of the squared test error is at the feasibility border, an infeasible "
        f"cell predicted feasible or the reverse (`border_error_share`; the released model: "
        f"{pct(released)} on its own test set, {pct(reweighted)} reweighted to our "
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
        f"optimum) is zero on {most} test patches for every foot ({range_pct(zero)})"
    )
    text += (
        ", and the median chosen cell is the optimum's."
        if max(median) == 0
        else f"; the median chosen cell lies {max(median) * 100:.0f} cm from the optimum's."
    )
    return text + "\n"
