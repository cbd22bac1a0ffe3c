"""Reading an explicit POMDP of a spec (``pomdp:``): rows, matrices per action, the start
belief, the discount and the reward rules, every number exact."""

from __future__ import annotations

from fractions import Fraction

from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from psrverify import limits, numeric
from psrverify.errors import PsrVerifyError, did_you_mean
from psrverify.pomdp import POMDP, SparseRows
from psrverify.rewards import Rewards, Rule
from psrverify.yamlnodes import NodeReader, is_null, key_path, kind

__all__ = ["ModelReader"]

_REWARD_KEYS = ("action", "state", "next_state", "observation", "value")


class ModelReader(NodeReader):
    """The explicit-POMDP sections of the spec format, one short method each."""

    def row(self, node: Node, columns: tuple[str, ...], path: str) -> tuple[Fraction, ...]:
        n = len(columns)
        if isinstance(node, ScalarNode) and not is_null(node) and node.value.strip() == "uniform":
            return tuple(Fraction(1, n) for _ in columns)
        if isinstance(node, SequenceNode):
            items = node.value
            if len(items) != n:
                shown = ", ".join(columns[:8]) + (", ..." if n > 8 else "")
                raise self.fail(node, path, f"row has {len(items)} entries, expected {n} ({shown})")
            values = [self.fraction(item, key_path(path, j)) for j, item in enumerate(items)]
        elif isinstance(node, MappingNode):
            values = [Fraction(0)] * n
            for key, (key_node, value_node) in self.free_mapping(node, path).items():
                if key not in columns:
                    raise self.fail(key_node, key_path(path, key), f"unknown name {key!r}" + did_you_mean(key, columns))
                values[columns.index(key)] = self.fraction(value_node, key_path(path, key))
        else:
            raise self.fail(node, path, f"expected a row (a list, a mapping name: p, or uniform), found {kind(node)}")
        for value in values:
            if value < 0:
                raise self.fail(node, path, f"row has a negative probability {numeric.short(value)}")
        total = sum(values, Fraction(0))
        if total != 1:
            raise self.fail(node, path, f"row sums to {numeric.short(total)}, not exactly 1")
        return tuple(values)

    def matrix(
        self, node: Node, rows: tuple[str, ...], columns: tuple[str, ...], path: str, *, square: bool
    ) -> tuple[tuple[Fraction, ...], ...]:
        if isinstance(node, ScalarNode) and not is_null(node):
            word = node.value.strip()
            if word == "uniform":
                return tuple(tuple(Fraction(1, len(columns)) for _ in columns) for _ in rows)
            if word == "identity" and square:
                return tuple(tuple(Fraction(int(i == j)) for j in range(len(columns))) for i in range(len(rows)))
            allowed = "identity, uniform" if square else "uniform"
            raise self.fail(
                node, path, f"expected a matrix (a list of rows, a mapping state: row, or {allowed}), found {word!r}"
            )
        if isinstance(node, SequenceNode):
            items = node.value
            if len(items) != len(rows):
                raise self.fail(node, path, f"matrix has {len(items)} rows, expected {len(rows)} (one per state)")
            return tuple(self.row(item, columns, key_path(path, i)) for i, item in enumerate(items))
        if isinstance(node, MappingNode):
            given = self.free_mapping(node, path)
            for key, (key_node, _) in given.items():
                if key not in rows:
                    raise self.fail(key_node, key_path(path, key), f"unknown state {key!r}" + did_you_mean(key, rows))
            missing = [r for r in rows if r not in given]
            if missing:
                raise self.fail(node, path, f"no row for state(s) {', '.join(missing)}")
            return tuple(self.row(given[r][1], columns, key_path(path, r)) for r in rows)
        raise self.fail(node, path, f"expected a matrix, found {kind(node)}")

    def per_action(
        self,
        node: Node,
        actions: tuple[str, ...],
        rows: tuple[str, ...],
        columns: tuple[str, ...],
        path: str,
        *,
        square: bool,
    ) -> tuple[tuple[tuple[Fraction, ...], ...], ...]:
        given = self.free_mapping(node, path)
        for key, (key_node, _) in given.items():
            if key != "*" and key not in actions:
                raise self.fail(
                    key_node,
                    key_path(path, key),
                    f"unknown action {key!r}" + did_you_mean(key, actions) + " ('*' means every other action)",
                )
        out = []
        for action in actions:
            if action in given:
                out.append(self.matrix(given[action][1], rows, columns, key_path(path, action), square=square))
            elif "*" in given:
                out.append(self.matrix(given["*"][1], rows, columns, key_path(path, "*"), square=square))
            else:
                raise self.fail(
                    node, path, f"no matrix for action {action!r} (give it, or '*' for every action not listed)"
                )
        return tuple(out)

    def explicit(self, node: Node, path: str, name: str) -> POMDP:
        required = ("states", "actions", "observations", "start", "T", "O")
        m = self.mapping(node, path, required + ("discount", "R"), required)
        states = self.names(m["states"][1], key_path(path, "states"), "states")
        actions = self.names(m["actions"][1], key_path(path, "actions"), "actions")
        observations = self.names(m["observations"][1], key_path(path, "observations"), "observations")
        n_s, n_a, n_o = len(states), len(actions), len(observations)
        entries = n_a * n_s * n_s + n_a * n_s * n_o
        try:
            limits.require("max_entries", entries, f"the model {name!r} ({entries} exact entries in T and O)")
        except PsrVerifyError as err:
            raise self.fail(node, path, err.what) from None
        transition = self.per_action(m["T"][1], actions, states, states, key_path(path, "T"), square=True)
        observation = self.per_action(m["O"][1], actions, states, observations, key_path(path, "O"), square=False)
        start = self.row(m["start"][1], states, key_path(path, "start"))
        discount = self.discount(m["discount"][1], key_path(path, "discount")) if "discount" in m else None
        rewards = self.rewards(m["R"][1], key_path(path, "R"), (actions, states, states, observations)) if "R" in m else Rewards()
        return POMDP(
            name=name,
            states=states,
            actions=actions,
            observations=observations,
            transition=tuple(SparseRows.from_dense(m, n_s) for m in transition),
            observation=tuple(SparseRows.from_dense(m, n_o) for m in observation),
            start=start,
            rewards=rewards,
            discount=discount,
            origin=f"{self.label}: {path}",
        )

    def discount(self, node: Node, path: str) -> Fraction:
        value = self.fraction(node, path)
        if not 0 < value <= 1:
            raise self.fail(node, path, f"the discount must lie in (0, 1], got {numeric.short(value)}")
        return value

    def rewards(self, node: Node, path: str, names: tuple[tuple[str, ...], ...]) -> Rewards:
        """Reward rules -> :class:`psrverify.rewards.Rewards` (ordered rules, nothing expanded).

        Each rule names an action, state, next state and observation (omitted or
        ``"*"``: every one) and a ``value``; later rules override earlier ones where
        both match, as ``R:`` lines do in a ``.POMDP`` file.
        """
        rules: list[Rule] = []
        for i, item in enumerate(self.sequence(node, path, "a list of reward rules such as {action: listen, value: -1}")):
            rule_path = key_path(path, i)
            m = self.mapping(item, rule_path, _REWARD_KEYS, ("value",))
            value = self.fraction(m["value"][1], key_path(rule_path, "value"))
            pattern: list[int | None] = []
            for key, choices in zip(_REWARD_KEYS[:4], names):
                given = "*" if key not in m else self.text(m[key][1], key_path(rule_path, key), f"a name or '*' for {key}")
                if given == "*":
                    pattern.append(None)
                elif given in choices:
                    pattern.append(choices.index(given))
                else:
                    raise self.fail(
                        m[key][1],
                        key_path(rule_path, key),
                        f"unknown {key.replace('_', ' ')} {given!r}" + did_you_mean(given, choices)
                        + f" (the model has {', '.join(choices[:8])}{', ...' if len(choices) > 8 else ''}; '*' means every one)",
                    )
            rules.append((pattern[0], pattern[1], pattern[2], pattern[3], value))
        return Rewards(tuple(rules))
