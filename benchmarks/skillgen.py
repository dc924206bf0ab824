"""Synthetic skills of N primitives for the check-speed benchmark (about 8 lines per primitive)."""

from __future__ import annotations


def chain_skill(primitives: int) -> str:
    """A valid net: a chain of search primitives on `peg_in_hole`, each with three stop conditions."""
    lines = [
        f'skill chain_{primitives} "generated chain of {primitives} primitives" {{',
        "    world peg_in_hole(clearance = 0.3 mm)",
        "    param speed = 5 mm/s",
        "    frame hole = object block.hole",
        "    signal depth = pose(hole).z",
        "    limits { force 40 N  time 10000 s }",
        "    defaults {",
        "        frame hole fixed",
        "        a b c: position 0 rad",
        "    }",
        "    start p0",
    ]
    for i in range(primitives):
        nxt = f"p{i + 1}" if i + 1 < primitives else "success"
        lines += [
            f"    primitive p{i} {{",
            "        x, y: velocity speed * cos(90 deg * time / 1 s)",
            f"        z: force {1 + i % 5} N",
            f"        until depth < {i % 7 + 0.5} mm -> {nxt}",
            "        until abs(force.x) > 4 N or holds_for(force.z > 15 N, 50 ms) -> failure \"jammed\"",
            "        timeout 2 s -> failure",
            "    }",
            "",
        ]
    lines.append("}")
    return "\n".join(lines) + "\n"
