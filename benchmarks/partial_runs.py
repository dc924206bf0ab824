"""Merging the results of partial benchmark runs (a row or a seed per process) into one."""

from __future__ import annotations


def merge_rows(parts: list[dict], order: str = "seed") -> list[dict]:
    """The rows of several results: a row without `runs` (no learning) is taken as it is, the `runs`
    of a learned row are pooled across the parts and sorted by `order`."""
    rows: dict[str, dict] = {}
    for part in parts:
        for row in part["rows"]:
            if "runs" not in row:
                rows[row["row"]] = row
                continue
            merged = rows.setdefault(row["row"], {"row": row["row"], "runs": []})
            merged["runs"] = sorted(merged["runs"] + row["runs"], key=lambda r: r[order])
    return list(rows.values())
