"""Reading merged ``results.json``: dotted-path lookup, the notebooks' sections and their
provenance (one code hash and one profile per run)."""

from __future__ import annotations

import json
from typing import Any

__all__ = [
    "SHARED_PROVENANCE",
    "lookup",
    "provenance_problems",
    "sections",
]


def lookup(results: dict[str, Any], key: str) -> Any:
    """The value at a dotted path (``"05_rmse_heatmap.network.test.rmse"``); KeyError if absent.
    List elements are selected by ``field=value[&field=value]`` segments
    (``platform.summary.foot=ball&planner=cnn``)."""
    value: Any = results
    for part in key.split("."):
        if isinstance(value, list) and "=" in part:  # select by fields: foot=ball&planner=cnn
            conditions = dict(p.split("=", 1) for p in part.split("&"))
            matches = [v for v in value if all(str(v.get(k)) == w for k, w in conditions.items())]
            if not matches:
                raise KeyError(key)
            value = matches[0]
        else:
            if not isinstance(value, dict) or part not in value:
                raise KeyError(key)
            value = value[part]
    return value


#: The provenance every notebook's section of ``results.json`` records (``metadata.<field>``)
#: that one run's sections share; ``metadata.commit`` may differ (a commit that changes no code).
SHARED_PROVENANCE = ("code_hash", "profile")


def sections(results: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The notebooks' sections of merged results: the entries named ``NN_...``."""
    return {
        name: value
        for name, value in results.items()
        if name[:2].isdigit() and name[2:3] == "_" and isinstance(value, dict)
    }


def provenance_problems(results: dict[str, Any]) -> list[str]:
    """Why ``results`` (a merged ``results.json``) is not the numbers of one run: a section
    without ``metadata.code_hash`` or ``metadata.profile``, or sections that differ in one
    (:data:`SHARED_PROVENANCE`; each value with the sections that hold it, a profile by the
    fields that differ). Empty when every section shares one code hash and one profile."""
    problems = []
    for field in SHARED_PROVENANCE:
        groups: dict[str, tuple[Any, list[str]]] = {}
        for name, section in sections(results).items():
            value = section.get("metadata", {}).get(field)
            if value is None:
                problems.append(f"{name}: no metadata.{field}")
                continue
            canonical = json.dumps(value, sort_keys=True)
            groups.setdefault(canonical, (value, []))[1].append(name)
        if len(groups) < 2:
            continue
        if field == "profile":
            fields = sorted({k for value, _ in groups.values() for k in value})
            differ = [
                k for k in fields if len({json.dumps(v.get(k)) for v, _ in groups.values()}) > 1
            ]
            labels = [", ".join(f"{k}={v.get(k)}" for k in differ) for v, _ in groups.values()]
        else:
            labels = [str(value)[:12] for value, _ in groups.values()]
        problems.append(
            f"metadata.{field} differs: "
            + "; ".join(
                f"{', '.join(names)}: {label}"
                for label, (_, names) in zip(labels, groups.values(), strict=True)
            )
        )
    return problems
