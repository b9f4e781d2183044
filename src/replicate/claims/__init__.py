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

from collections.abc import Callable, Mapping
from typing import Any

from replicate.claims.ablation import ABLATION_FILE, render_ablation
from replicate.claims.data import (
    render_dataset,
    render_foot_model,
    render_rebalancing,
    render_training,
)
from replicate.claims.grip import render_grip
from replicate.claims.network import render_network, render_offline
from replicate.claims.study import render_study
from replicate.claims.walks import render_walks
from replicate.claims.words import FEET, claims_markers, join, render_safely, side, sides_phrase
from replicate.profiles import get_profile

__all__ = [
    "CLAIMS",
    "FEET",
    "FILE_CLAIMS",
    "claims_markers",
    "join",
    "render_ablation",
    "render_dataset",
    "render_foot_model",
    "render_grip",
    "render_network",
    "render_offline",
    "render_rebalancing",
    "render_safely",
    "render_study",
    "render_training",
    "render_walks",
    "side",
    "sides_phrase",
]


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


def _ablation(committed: Mapping[str, Any]) -> str:
    from_profile = get_profile("default").distance_loss
    return render_ablation(committed, distance_loss=from_profile)


#: profile -> claim blocks rendered from a committed file of their own instead of results.json:
#: name -> (the file, relative to the repository, render(its JSON)).
FILE_CLAIMS: dict[str, dict[str, tuple[str, Callable[[Mapping[str, Any]], str]]]] = {
    "default": {"ablation": (ABLATION_FILE, _ablation)},
}
