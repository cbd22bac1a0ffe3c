"""Writers of standard large benchmark POMDPs as Cassandra ``.POMDP`` text.

    python benchmarks/large_models.py tag -o tag.POMDP
    python benchmarks/large_models.py rocksample --size 4 --rocks 4 -o rs44.POMDP

- **Tag** (Pineau, Gordon & Thrun 2003): a robot chases an opponent on the
  29-cell map (a 2 x 10 corridor with a 3 x 3 block above columns 5-7).  A state
  is (robot cell, opponent cell or *tagged*): 29 x 30 = 870 states.  Actions
  N, S, E, W move the robot deterministically (a wall leaves it in place);
  ``tag`` ends the episode in the tagged state if both are in one cell.  The
  opponent moves away from the robot: each move that increases the Manhattan
  distance (and is not into a wall) with an equal share of 0.8, otherwise it
  stays; with no such move it stays (shares written with 6 decimals, the
  last entry of each row closing it to exactly 1).  The robot observes its own cell, or
  ``seen`` when the opponent shares it.  Rewards: -1 per move, +10 for a
  successful tag, -10 for a failed one.  Start: robot and opponent uniform and
  independent.
- **RockSample(n, k)** (Smith & Simmons 2004): an n x n grid with k rocks, each
  good or bad; a state is (cell, rock qualities) plus an exit state: n² 2^k + 1.
  Actions N, S, E, W, ``sample``, ``check1..k``; moving east off the grid
  reaches the exit (+10, absorbing).  Sampling a good rock gives +10 and makes
  it bad, a bad one -10.  ``check_i`` reports the rock's quality correctly
  with probability (1 + 2^(-d/20)) / 2, d the Euclidean distance, written
  with 6 decimals (the .POMDP files in circulation round it too; here each
  row is then closed exactly).  Rock positions are ours, listed in
  :data:`ROCKS`; the start cell is (0, n // 2) with rocks uniform.

Both writers emit only nonzero ``T:``/``O:`` entries and ``R:`` rules with
wildcards, so the files are small (Tag: ~1 MB).
"""

from __future__ import annotations

import argparse
import math
from fractions import Fraction
from pathlib import Path

__all__ = ["TAG_MAP", "ROCKS", "tag_text", "rocksample_text"]

#: The Tag map: '.' a free cell, '#' a wall (rows from the top).
TAG_MAP = (
    "#####...##",
    "#####...##",
    "#####...##",
    "..........",
    "..........",
)

#: Rock cells (column, row) of RockSample(n, k), by (n, k).
ROCKS = {(4, 4): ((3, 1), (2, 1), (1, 3), (1, 0)), (5, 7): ((1, 0), (2, 1), (1, 2), (2, 2), (4, 3), (0, 4), (3, 4))}

_MOVES = {"N": (0, -1), "S": (0, 1), "E": (1, 0), "W": (-1, 0)}


def _decimal(x: Fraction) -> str:
    """``x`` as an exact decimal string (its denominator must divide a power of 10)."""
    scale = 1
    while (x * scale).denominator != 1:
        scale *= 10
        if scale > 10**12:
            raise ValueError(f"{x} has no short exact decimal")
    digits = len(str(scale)) - 1
    whole, frac = divmod(int(x * scale), scale)
    return str(whole) if not digits else f"{whole}.{frac:0{digits}d}".rstrip("0").rstrip(".")


def _row(probabilities: list[Fraction]) -> list[str]:
    """A distribution as 6-decimal strings whose values sum to exactly 1 (the last entry closes the row)."""
    rounded = [Fraction(round(p * 10**6), 10**6) for p in probabilities[:-1]]
    return [_decimal(p) for p in rounded] + [_decimal(1 - sum(rounded, Fraction(0)))]


def tag_text() -> str:
    cells = [(c, r) for r, line in enumerate(TAG_MAP) for c, ch in enumerate(line) if ch == "."]
    index = {cell: i for i, cell in enumerate(cells)}

    def move(cell: tuple[int, int], d: tuple[int, int]) -> tuple[int, int]:
        target = (cell[0] + d[0], cell[1] + d[1])
        return target if target in index else cell

    names = [f"r{i}_o{j}" for i in range(len(cells)) for j in range(len(cells))] + [f"r{i}_tagged" for i in range(len(cells))]
    lines = [
        "# Tag (Pineau, Gordon & Thrun 2003), written by benchmarks/large_models.py",
        "discount: 0.95",
        "values: reward",
        f"states: {' '.join(names)}",
        "actions: N S E W tag",
        f"observations: {' '.join(f'at{i}' for i in range(len(cells)))} seen",
    ]
    n_cells = len(cells)
    # uniform over the untagged states (1/841 has no decimal expansion)
    lines.append("start include: " + " ".join(names[: n_cells * n_cells]))

    def opponent_moves(robot: tuple[int, int], opp: tuple[int, int]) -> dict[tuple[int, int], Fraction]:
        dist = abs(robot[0] - opp[0]) + abs(robot[1] - opp[1])
        away = []
        for d in _MOVES.values():
            target = (opp[0] + d[0], opp[1] + d[1])
            if target in index and abs(robot[0] - target[0]) + abs(robot[1] - target[1]) > dist:
                away.append(target)
        out: dict[tuple[int, int], Fraction] = {opp: Fraction(1) if not away else Fraction(1, 5)}
        for target in away:
            out[target] = out.get(target, Fraction(0)) + Fraction(4, 5) / len(away)
        return out

    for i, robot in enumerate(cells):
        for j, opp in enumerate(cells):
            s = f"r{i}_o{j}"
            for action, d in list(_MOVES.items()) + [("tag", (0, 0))]:
                if action == "tag" and robot == opp:
                    lines.append(f"T: tag : {s} : r{i}_tagged 1")
                    continue
                new_robot = move(robot, d)
                targets = opponent_moves(new_robot, opp)
                for target, p in zip(targets, _row(list(targets.values()))):
                    lines.append(f"T: {action} : {s} : r{index[new_robot]}_o{index[target]} {p}")
    for i in range(n_cells):
        for action in ("N", "S", "E", "W", "tag"):
            lines.append(f"T: {action} : r{i}_tagged : r{i}_tagged 1")
    for i in range(n_cells):
        for j in range(n_cells):
            lines.append(f"O: * : r{i}_o{j} : {'seen' if i == j else f'at{i}'} 1")
        lines.append(f"O: * : r{i}_tagged : at{i} 1")
    lines.append("R: * : * : * : * -1")
    lines.append("R: tag : * : * : * -10")
    for i in range(n_cells):
        lines.append(f"R: tag : r{i}_o{i} : * : * 10")
        lines.append(f"R: * : r{i}_tagged : * : * 0")
    return "\n".join(lines) + "\n"


def rocksample_text(n: int = 4, k: int = 4) -> str:
    rocks = ROCKS[(n, k)]
    cells = [(c, r) for r in range(n) for c in range(n)]
    qualities = range(1 << k)  # bit i set: rock i is good
    names = [f"c{c}{r}_q{q:0{k}b}" for (c, r) in cells for q in qualities] + ["exit"]
    lines = [
        f"# RockSample({n},{k}) (Smith & Simmons 2004), written by benchmarks/large_models.py",
        "discount: 0.95",
        "values: reward",
        f"states: {' '.join(names)}",
        "actions: N S E W sample " + " ".join(f"check{i + 1}" for i in range(k)),
        "observations: none good bad",
    ]
    start_cell = (0, n // 2)
    lines.append("start include: " + " ".join(f"c{start_cell[0]}{start_cell[1]}_q{q:0{k}b}" for q in qualities))
    for (c, r) in cells:
        for q in qualities:
            s = f"c{c}{r}_q{q:0{k}b}"
            for action, (dc, dr) in _MOVES.items():
                nc, nr = c + dc, r + dr
                if nc >= n:
                    lines.append(f"T: {action} : {s} : exit 1")
                else:
                    nc, nr = min(max(nc, 0), n - 1), min(max(nr, 0), n - 1)
                    lines.append(f"T: {action} : {s} : c{nc}{nr}_q{q:0{k}b} 1")
            rock = rocks.index((c, r)) if (c, r) in rocks else None
            q2 = q & ~(1 << rock) if rock is not None else q
            lines.append(f"T: sample : {s} : c{c}{r}_q{q2:0{k}b} 1")
            for i in range(k):
                lines.append(f"T: check{i + 1} : {s} : {s} 1")
    for action in ["N", "S", "E", "W", "sample"] + [f"check{i + 1}" for i in range(k)]:
        lines.append(f"T: {action} : exit : exit 1")
    lines.append("O: * : * : none 1")
    for (c, r) in cells:
        for q in qualities:
            s = f"c{c}{r}_q{q:0{k}b}"
            for i, (rc, rr) in enumerate(rocks):
                right = Fraction(f"{(1 + 2 ** (-math.hypot(rc - c, rr - r) / 20)) / 2:.6f}")
                good = bool(q >> i & 1)
                lines.append(f"O: check{i + 1} : {s} : good {_decimal(right if good else 1 - right)}")
                lines.append(f"O: check{i + 1} : {s} : bad {_decimal(1 - right if good else right)}")
                lines.append(f"O: check{i + 1} : {s} : none 0")
    lines.append("R: E : * : exit : * 10")
    lines.append("R: * : exit : * : * 0")
    for i, (c, r) in enumerate(rocks):
        for q in qualities:
            good = bool(q >> i & 1)
            lines.append(f"R: sample : c{c}{r}_q{q:0{k}b} : * : * {10 if good else -10}")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("model", choices=["tag", "rocksample"])
    parser.add_argument("--size", type=int, default=4, help="RockSample grid size n")
    parser.add_argument("--rocks", type=int, default=4, help="RockSample rock count k")
    parser.add_argument("-o", "--out", type=Path, required=True, help="the .POMDP file to write")
    args = parser.parse_args()
    text = tag_text() if args.model == "tag" else rocksample_text(args.size, args.rocks)
    args.out.write_text(text)


if __name__ == "__main__":
    main()
