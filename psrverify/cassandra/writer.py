"""Writing a POMDP as a ``.POMDP`` file that pomdp-solve and SARSOP read, or in psrverify's exact dialect.

:func:`export` returns the text and the warnings (what the file does not say
exactly); :func:`dumps` returns only the text.  The standard file (the default):

- ``discount:``: the ``discount`` argument, else the model's, else 0.95 (warned);
- ``values:``, ``states:``, ``actions:``, ``observations:``; names that are not
  tokens (Pocman's ``2-1``) are declared by count, named in a ``#!psrverify``
  comment (which solvers skip), and referred to by index;
- ``start:`` as decimals, or ``uniform``;
- ``T:`` and ``O:`` as matrices (sparse entry lines above ``DENSE_LIMIT`` states);
  a row that is exactly uniform but has no finite decimal (1/7) is written
  ``uniform``, which is exact, on a line of its own as in Cassandra's example
  files (pomdp-toolkit 0.0.4 misreads ``T: a : s uniform`` on one line);
- ``R:`` lines: the model's rules in order (later wins), or for Pocman models,
  whose rewards live only in the observation names ``"<sensor><sign><reward>"``,
  one ``R: * : * : * : <o> <reward>`` per observation; ``R: * : * : * : * 0``
  if the model has no rewards at all (solvers need an ``R:`` line);
- numbers: exact decimals when every value has one, else rows rounded as in
  :mod:`.numbers` (each printed row sums to exactly 1), with a warning that the
  file is not exact; ``decimals=N`` rounds everything to ``N`` places;
- ``OO:`` overrides (observation depending on the previous state too) are
  expanded into extra states (:mod:`.expand`), an equivalent process.

``keep_extensions=True`` writes psrverify's exact dialect instead: ``p/q``
fractions and ``OO:`` lines, no default discount or derived rewards, so ``loads(dumps(m,
keep_extensions=True))`` is ``m`` for every model.
"""

from __future__ import annotations

import itertools
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import NamedTuple

from psrverify.cassandra.expand import expand_overrides
from psrverify.cassandra.lexer import is_token
from psrverify.cassandra.numbers import Numbers, default_places
from psrverify.io import write_atomic
from psrverify.errors import CassandraError, InvalidArgument, PsrVerifyError
from psrverify.validation import check_bool, is_integer
from psrverify.notation import is_paper_label, split_observation_label
from psrverify.numeric import short
from psrverify.pomdp import POMDP
from psrverify.rewards import Rewards, Rule

__all__ = ["Export", "export", "dumps", "dump", "model_rewards", "DENSE_LIMIT", "DEFAULT_DISCOUNT"]

#: Above this many states, T and O are written as sparse entry lines.
DENSE_LIMIT = 32
#: The discount written when neither the model nor the caller gives one.
DEFAULT_DISCOUNT = Fraction(95, 100)


class Export(NamedTuple):
    """A written file: its text, its warnings, and whether it is exact.

    ``exact``: every probability, reward and discount of the model is written
    exactly and no ``OO:`` was expanded, so reading the text back gives the same
    model (plus what the warnings say was added: a default discount, rewards
    from Pocman observation names, an all-zero ``R:`` line).
    """

    text: str
    warnings: tuple[str, ...]
    exact: bool


def model_rewards(model: POMDP) -> Rewards:
    """The rewards a file of ``model`` carries: its own rules, else those folded into Pocman
    observation names (``R: * : * : * : o r``)."""
    own = Rewards.coerce(model.rewards)
    if own or not model.observations or not all(is_paper_label(o) for o in model.observations):
        return own
    rules: list[Rule] = []
    for o, label in enumerate(model.observations):
        reward = Fraction(split_observation_label(label)[1])
        if reward:
            rules.append((None, None, None, o, reward))
    return Rewards(tuple(rules))


@dataclass
class _Out:
    """The lines being written and the references (names or indices) lines use."""

    body: list[str]
    refs: dict[str, tuple[str, ...]]
    fmt: Numbers


def export(
    model: POMDP,
    *,
    discount: Fraction | None = None,
    decimals: int | None = None,
    keep_extensions: bool = False,
) -> Export:
    """Write ``model`` as ``.POMDP`` text; see the module docstring for what is written."""
    _check_arguments(model, discount, decimals, keep_extensions)
    warnings: list[str] = []
    rewards = Rewards.coerce(model.rewards) if keep_extensions else model_rewards(model)
    if rewards is not model.rewards and rewards and not keep_extensions:
        warnings.append("rewards written from the observation names (Pocman): R: * : * : * : <o> <reward>")
    expanded = bool(model.observation_overrides) and not keep_extensions
    if expanded:
        model, added = expand_overrides(model, rewards)
        rewards = Rewards.coerce(model.rewards)
        warnings.append(
            f"OO: overrides expanded into {added} extra state(s) (an equivalent process on every "
            "action/observation sequence; pass keep_extensions / --keep-extensions to keep OO: lines)"
        )
    longest = max(model.n_states, model.n_observations)
    fmt = Numbers(
        places=decimals if decimals is not None else default_places(longest),
        forced=decimals is not None,
        fractions=keep_extensions and decimals is None,
    )
    out = _Out([], {}, fmt)
    written_discount = _preamble(out, model, discount, keep_extensions, warnings)
    _start(out, model)
    _matrices(out, "T", model.transition, "states", model)
    _matrices(out, "O", model.observation, "observations", model)
    _overrides(out, model)
    _rewards(out, rewards, model, keep_extensions, warnings)
    if fmt.rounded:
        warnings.append(
            f"{fmt.rounded} row(s) or value(s) have no exact {fmt.places}-place decimal and were rounded to "
            f"{fmt.places} places (each row still sums to exactly 1): the file is NOT exact"
        )
    if fmt.zeroed:
        warnings.append(f"{fmt.zeroed} positive probabilities were rounded to 0: raise the number of decimals")
    header = _header(model, fmt, written_discount)
    exact = not fmt.rounded and not expanded
    return Export("\n".join(header + [""] + out.body) + "\n", tuple(warnings), exact)


def dumps(
    model: POMDP,
    *,
    discount: Fraction | None = None,
    decimals: int | None = None,
    keep_extensions: bool = False,
) -> str:
    """The text of :func:`export` (warnings dropped)."""
    return export(model, discount=discount, decimals=decimals, keep_extensions=keep_extensions).text


def _check_arguments(model: object, discount: object, decimals: object, keep_extensions: object) -> None:
    if not isinstance(model, POMDP):
        raise CassandraError(f"dumps: model must be a psrverify.pomdp.POMDP, got {type(model).__name__}")
    if decimals is not None and (not is_integer(decimals) or decimals < 1):
        raise CassandraError(f"dumps: decimals must be None or an integer >= 1, got {decimals!r}")
    if discount is not None and (not isinstance(discount, (Fraction, int)) or not 0 <= discount <= 1):
        raise InvalidArgument(f"dumps: discount must be None or an exact number in [0, 1], got {discount!r}")
    check_bool("dumps: keep_extensions", keep_extensions)
    if model.values not in ("reward", "cost"):
        raise CassandraError(f"dumps: values must be 'reward' or 'cost', got {model.values!r}")
    if model.discount is not None and not 0 <= model.discount <= 1:
        raise CassandraError(f"dumps: the discount {short(model.discount)} is not in [0, 1]")


# ----------------------------------------------------------------- sections
def _preamble(
    out: _Out, model: POMDP, discount: Fraction | None, keep_extensions: bool, warnings: list[str]
) -> Fraction | None:
    written = Fraction(discount) if discount is not None else model.discount
    if written is None and not keep_extensions:
        written = DEFAULT_DISCOUNT
        warnings.append("the model has no discount: wrote the default 'discount: 0.95' (choose one with --discount)")
    elif discount is not None and model.discount is not None and discount != model.discount:
        warnings.append(f"discount {short(discount)} written instead of the model's {short(model.discount)}")
    if written is not None:
        out.body.append(f"discount: {out.fmt.scalar(written)}")
    out.body.append(f"values: {model.values}")
    for word, names in (("states", model.states), ("actions", model.actions), ("observations", model.observations)):
        lines, use_names = _names_lines(word, names)
        out.body.extend(lines)
        out.refs[word] = names if use_names else tuple(str(i) for i in range(len(names)))
    return written


def _names_lines(word: str, names: tuple[str, ...]) -> tuple[list[str], bool]:
    """The preamble line(s) for one set, and whether later lines may use the names."""
    if names == tuple(str(i) for i in range(len(names))):
        return [f"{word}: {len(names)}"], False
    if all(is_token(n) for n in names):
        chunks = [" ".join(names[i : i + 12]) for i in range(0, len(names), 12)]
        return [f"{word}: " + "\n    ".join(chunks)], True
    return [f"{word}: {len(names)}", f"#!psrverify {word}: {json.dumps(list(names))}"], False


def _is_uniform(row: Sequence[Fraction]) -> bool:
    return all(v == row[0] for v in row)


def _start(out: _Out, model: POMDP) -> None:
    if _is_uniform(model.start) and not out.fmt.forced:
        out.body += ["", "start: uniform"]
    else:
        out.body += ["", "start:", " ".join(out.fmt.row(model.start))]


def _matrices(out: _Out, keyword: str, tables: tuple, cols_word: str, model: POMDP) -> None:
    """``T:`` or ``O:``, one matrix per action (``*`` when all actions share it)."""
    n_a, n_s = model.n_actions, model.n_states
    A, S, cols = out.refs["actions"], out.refs["states"], out.refs[cols_word]
    same = n_a > 1 and all(t == tables[0] for t in tables[1:])
    for act, table in [("*", tables[0])] if same else [(A[a], tables[a]) for a in range(n_a)]:
        out.body.append("")
        # Rows that are exactly uniform but have no finite decimal (1/7) are written
        # 'uniform' (exact) after the matrix, which they override.
        uniform = set() if out.fmt.forced else {
            s for s, row in enumerate(table) if _is_uniform(row) and not out.fmt.exact_ok(row[0])
        }
        if len(uniform) == n_s:
            out.body += [f"{keyword}: {act}", "uniform"]
            continue
        if n_s <= DENSE_LIMIT:
            out.body.append(f"{keyword}: {act}")
            out.body.extend(
                " ".join(["0"] * len(row) if s in uniform else out.fmt.row(row)) for s, row in enumerate(table)
            )
        else:
            for s, row in enumerate(table):
                for j, text in enumerate([] if s in uniform else out.fmt.row(row)):
                    if text != "0":
                        out.body.append(f"{keyword}: {act} : {S[s]} : {cols[j]} {text}")
        for s in sorted(uniform):
            out.body += [f"{keyword}: {act} : {S[s]}", "uniform"]


def _overrides(out: _Out, model: POMDP) -> None:
    if not model.observation_overrides:
        return
    A, S = out.refs["actions"], out.refs["states"]
    out.body.append("")
    for (a, s, s2), row in model.observation_overrides:
        out.body.append(f"OO: {A[a]} : {S[s]} : {S[s2]}")
        out.body.append(" ".join(out.fmt.row(row)))


def _rewards(out: _Out, rewards: Rewards, model: POMDP, keep_extensions: bool, warnings: list[str]) -> None:
    sizes = (model.n_actions, model.n_states, model.n_states, model.n_observations)
    rules = list(rewards.iter_rules())
    explicit = _explicit(rules) if rules else None
    if explicit is not None:
        rules = _compress(explicit, sizes)
    if not rules and not keep_extensions:
        rules = [(None, None, None, None, Fraction(0))]
        warnings.append("the model has no rewards: wrote 'R: * : * : * : * 0'")
    if not rules:
        return
    out.body.append("")
    pos = (out.refs["actions"], out.refs["states"], out.refs["states"], out.refs["observations"])
    for rule in rules:
        where = " : ".join("*" if x is None else pos[i][x] for i, x in enumerate(rule[:4]))
        out.body.append(f"R: {where} {out.fmt.scalar(rule[4])}")


def _explicit(rules: list[Rule]) -> dict[tuple[int, int, int, int], Fraction] | None:
    """The rules as ``(a, s, s', o) -> value`` entries (a later rule wins), or None if one has a ``*``."""
    out: dict[tuple[int, int, int, int], Fraction] = {}
    for a, s, s2, o, value in rules:
        if a is None or s is None or s2 is None or o is None:
            return None
        out[(a, s, s2, o)] = value
    return out


def _compress(rewards: dict[tuple[int, int, int, int], Fraction], sizes: tuple[int, int, int, int]) -> list[Rule]:
    """Cover explicit nonzero rewards with few ``R:`` lines, using ``*`` greedily.

    A line with ``*`` is written only when every entry it expands to has that
    same value, so lines never conflict and their order does not matter.
    """
    by_value: dict[Fraction, set[tuple[int, int, int, int]]] = {}
    for k, v in rewards.items():
        if v:
            by_value.setdefault(v, set()).add(k)
    masks = sorted((tuple(bool(m >> i & 1) for i in range(4)) for m in range(16)), key=lambda m: (-sum(m), m))
    out: list[Rule] = []
    for value in sorted(by_value):
        keys = by_value[value]
        covered: set[tuple[int, int, int, int]] = set()
        for mask in masks:
            if len(covered) == len(keys):
                break
            span = 1
            for i in range(4):
                span *= sizes[i] if mask[i] else 1
            if span > len(keys):
                continue
            for proj in {tuple(None if mask[i] else k[i] for i in range(4)) for k in keys - covered}:
                ranges = [range(sizes[i]) if x is None else (x,) for i, x in enumerate(proj)]
                if all(k in keys for k in itertools.product(*ranges)):
                    out.append((proj[0], proj[1], proj[2], proj[3], value))
                    covered.update((a, s, s2, o) for a, s, s2, o in itertools.product(*ranges))
    out.sort(key=lambda rule: tuple(-1 if x is None else x for x in rule[:4]))
    return out


def _header(model: POMDP, fmt: Numbers, written_discount: Fraction | None) -> list[str]:
    header = [f"# {_one_line(model.name)}: written by psrverify"]
    if model.origin:
        header.append(f"# from {_one_line(model.origin)}")
    if fmt.written_fractions:
        header.append(
            "# values that are not finite decimals (such as 1/3) are written as exact fractions p/q,"
            " which only psrverify reads"
        )
    if fmt.rounded:
        header.append(
            f"# values that are not finite decimals were rounded to {fmt.places} decimal places (rows still sum"
            " to exactly 1): this file is NOT exact"
        )
    if model.observation_overrides:
        header.append("# OO: lines (observation depends on the previous state too) are a psrverify extension")
    if written_discount is None:
        header.append("# the model has no discount; pomdp-solve needs a 'discount:' line")
    elif model.discount is None:
        header.append(f"# the model has no discount; {fmt.scalar(written_discount)} was written")
    return header


def _one_line(text: str) -> str:
    return " ".join(text.split())


def dump(
    model: POMDP,
    path: str | os.PathLike[str],
    *,
    discount: Fraction | None = None,
    decimals: int | None = None,
    keep_extensions: bool = False,
) -> Export:
    """Write :func:`export` output to ``path`` atomically; return the export (for its warnings)."""
    result = export(model, discount=discount, decimals=decimals, keep_extensions=keep_extensions)
    try:
        write_atomic(Path(path), result.text)
    except CassandraError:
        raise
    except PsrVerifyError as exc:
        raise CassandraError(f"cannot write the file: {exc.what}", where=str(path)) from None
    return result

