"""The paper's published numbers, in one place, each cited to where the paper gives it.

Comparison only: nothing here is used to train, tune or select anything. ``results.md`` puts our
numbers beside these (:data:`RESULTS`), the README's summary block and the notebooks quote them,
the plots draw them as references and the benchmarks use them as targets. One exception to "the
paper's text", marked as such: :data:`RELEASED_MODEL`, recomputed from the authors' released
confusion matrix (``reference/``).
"""

from __future__ import annotations

__all__ = [
    "DATASET",
    "FIG6_MAX_COST_SAMPLES",
    "LATENCY_MS",
    "PARAMETERS",
    "PLATFORM",
    "REFERENCE_SPEED_MPS",
    "RELEASED_MODEL",
    "RESULTS",
    "RMSE_BOUND",
    "STUCK",
    "TABLE_I",
    "TRAINING",
]

#: Sec. VI, Figs. 11-15 (text): max |pitch|, |roll| [deg] on the platform and the mean speed
#: [m/s]; one run each at a 0.4 m/s reference; with soft feet the baseline got stuck.
PLATFORM = {
    "ball": {"baseline": {"pitch": 6.16, "roll": 6.36}, "ours": {"pitch": 3.98, "roll": 4.67}},
    "soft": {"baseline": {"pitch": 5.40, "roll": 7.34}, "ours": {"pitch": 4.28, "roll": 3.97}},
    "speed_mps": {"baseline": 0.0288, "ours": 0.0197},
    "notes": "soft feet: the baseline got stuck; 0.4 m/s reference speed; one run each",
}

#: Sec. VI-B (text): with soft feet the baseline (FreeGait) got stuck repeating a step; ours did
#: not. Runs per condition: one each.
STUCK = {"soft": {"baseline": 1, "ours": 0}, "ball": {"baseline": 0, "ours": 0}}

#: Sec. VII-C (text): the reference velocity of every run [m/s].
REFERENCE_SPEED_MPS = 0.4

#: Sec. VII-C (text): latency. Ours: 8.5 ms per inference over 1,600 candidates (40 x 40),
#: onboard; the baseline [19]: 0.5-2.5 ms per candidate.
LATENCY_MS = {"cnn_per_map": 8.5, "candidates": 1600, "baseline_per_candidate": (0.5, 2.5)}

#: Sec. IV-B: 13 uniformly spaced feet of the (C_p, C_r) plane, 20,000 random 40 x 40 maps each.
DATASET = {"feet": 13, "maps_per_foot": 20_000, "patch_cells": 40}

#: Fig. 6 caption (Sec. IV-B): samples with the maximum cost (outside the leg's workspace).
FIG6_MAX_COST_SAMPLES = 4_110_469

#: Table I (Sec. IV-B): the labels before ("raw") and after ("preprocessed") Algorithm 1:
#: number of classes N, SEI (eq. 10) and the average bin width [levels].
TABLE_I = {
    "raw": {"classes": 256, "sei": 0.69, "mean_bin_width": 1.0},
    "preprocessed": {"classes": 17, "sei": 0.90, "mean_bin_width": 14.5},
}

#: Sec. IV-A (Fig. 5): trainable parameters of the network.
PARAMETERS = 2_067_934

#: Table II (Sec. IV-C): training hyperparameters; Sec. IV-D: the CNN was trained for 300 epochs.
TRAINING = {
    "learning_rate": 5e-4,
    "batch_size": 8,
    "max_epochs": 400,
    "weight_decay": 1e-4,
    "dropout": 0.3,
    "momentum": 0.7,
    "epochs_run": 300,
}

#: Sec. VII-A (text, Fig. 8): "The RMSE is always less than 1" [classes] over the design space.
RMSE_BOUND = 1.0

#: Not the paper's text: eq. 13's metrics of the authors' released model on its own test split,
#: recomputed from the confusion matrix it ships (``reference/README.md``; 21 classes, 84,000
#: test maps); ``tests/test_evaluate.py`` recomputes them.
RELEASED_MODEL = {"accuracy": 0.892, "rmse": 0.591, "within_one": 0.988, "miou": 0.746}

_T1 = TABLE_I
_P = PLATFORM

#: The paper column of ``results.md``, one entry per row of :data:`replicate.results.ROWS`
#: (keyed as there); each built from the cited numbers above.
RESULTS = {
    "feet": "3 feet as points of the (C_p, C_r) plane",  # Sec. III-C, Fig. 3
    "fig4": "ball -> hollow, flat -> flat, soft -> bump",  # Fig. 4
    "table1": (
        f"{_T1['raw']['classes']} / {_T1['raw']['sei']:.2f} -> "
        f"{_T1['preprocessed']['classes']} / {_T1['preprocessed']['sei']:.2f}, "
        f"width {_T1['preprocessed']['mean_bin_width']}"
    ),  # Table I
    "parameters": f"{PARAMETERS:,}",  # Sec. IV-A
    "training": f"up to {TRAINING['max_epochs']} epochs, early stopping",  # Table II
    "test": "released model on its test set: "
    + ", ".join(
        f"{RELEASED_MODEL[k]:.3f}" for k in ("accuracy", "rmse", "within_one", "miou")
    ),  # the authors' release
    "test_feasibility": "not reported",  # the paper gives the overall metrics only
    "fig8": f"RMSE < {RMSE_BOUND:.0f} class over the design space",  # Sec. VII-A, Fig. 8
    "latency_cnn": (
        f"{LATENCY_MS['cnn_per_map']} ms for {LATENCY_MS['candidates']:,} candidates (onboard)"
    ),  # Sec. VII-C
    "latency_baseline": "{}-{} ms per candidate".format(
        *LATENCY_MS["baseline_per_candidate"]
    ),  # Sec. VII-C
    "platform_ball_cnn": f"{_P['ball']['ours']['pitch']:.2f}, {_P['ball']['ours']['roll']:.2f}",
    "platform_ball_baseline": (
        f"{_P['ball']['baseline']['pitch']:.2f}, {_P['ball']['baseline']['roll']:.2f}"
    ),  # Sec. VI-A
    "platform_soft_cnn": f"{_P['soft']['ours']['pitch']:.2f}, {_P['soft']['ours']['roll']:.2f}",
    "platform_soft_baseline": (
        f"{_P['soft']['baseline']['pitch']:.2f}, {_P['soft']['baseline']['roll']:.2f} (got stuck)"
    ),  # Sec. VI-B
    "speed": (
        f"{_P['speed_mps']['ours']} vs {_P['speed_mps']['baseline']} "
        f"({REFERENCE_SPEED_MPS} m/s reference)"
    ),  # Sec. VII-C
    "stuck": (
        f"{STUCK['ball']['ours'] + STUCK['soft']['ours']} vs "
        f"{STUCK['ball']['baseline'] + STUCK['soft']['baseline']} (soft feet)"
    ),  # Sec. VI-B
}
