"""Policy specs from the command line's text: ``--policies`` lists and single specs.

A spec is either ``KIND`` / ``KIND:OPTION=VALUE,...`` with ``KIND`` one of
:data:`SPEC_KINDS`, or a path to a trained model (:mod:`.model_loading`):

* ``baseline:kth=table`` / ``baseline:kth=table,weight=0.003`` / ``baseline:kth=table,table=PATH.npz``: the
  baseline with k_th chosen per task from a k_th table (:mod:`orv_gym.yardsticks.table`; by default the shipped
  table of the valve and bundle size, ``docs/results/yardsticks/``), acting through ``action_mode="threshold"``;
  ``weight``: the member of the table's family for that energy weight;
* ``baseline`` / ``baseline:kth=0.8`` / ``baseline:controller=study,kth=0.8``:
  the baseline controller, by default the corrected law (``controller=study``:
  the study's printed law). The env runs it itself (``action_mode="residual"``,
  ``kth=...``, ``controller=...``) and the policy sends zero actions, which
  reproduces ``orv-simulate`` exactly.
  :class:`orv_gym.baseline_policy.BaselinePolicy` acting through
  ``action_mode="direct"`` (the SB3 ``predict`` path) gives the same numbers
  to the float32 rounding of the observation it reads (tested).
* a run folder written by the training or by the RL Zoo, or a ``.zip`` model
  file inside one; it is evaluated on the valve of its env id only;
* in a ``--policies`` list, a multi-seed root (``seeds.json``): each of its
  seeds, labelled ``ROOT/seed_<N>``.

:func:`parse_policy` dispatches on the kind in one place, :data:`SPEC_KINDS`:
a new kind is one :class:`SpecKind` there (its options, each with its value
parser, and the function that builds the spec from them), and
:func:`split_policy_list` keeps any kind's ``,OPTION=VALUE`` parts in its spec.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ..params import CONTROLLER_LAWS
from .conditions import EvaluationError
from .model_loading import final_model, is_seeds_root, learned_spec, run_label, seed_runs
from .policy_spec import PolicySpec, baseline_spec, table_spec

# an option's value parser: (the whole spec text, the value's text) -> the value; EvaluationError naming both
OptionParser = Callable[[str, str], Any]


@dataclass(frozen=True)
class SpecKind:
    """One kind of spec: ``NAME`` or ``NAME:OPTION=VALUE,...``."""

    name: str
    options: Mapping[str, OptionParser]  # option -> its value's parser, in the order the usage names them
    build: Callable[[str, dict[str, Any]], PolicySpec]  # (spec text, the parsed options given) -> the spec
    usage: str  # the message for an unknown option or an empty value

    def parse(self, text: str) -> PolicySpec:
        """The spec of ``text`` (``NAME`` or ``NAME:...``): options in order, a repeated option's last value kept."""
        values: dict[str, Any] = {}
        for part in filter(None, text.split(":", 1)[1].split(",") if ":" in text else []):
            key, _, value = part.partition("=")
            key, value = key.strip(), value.strip()
            if key not in self.options or not value:
                raise EvaluationError(f"policy spec {text!r}: {self.usage}")
            values[key] = self.options[key](text, value)
        return self.build(text, values)


def _kth_value(text: str, value: str) -> float | str:
    if value == "table":
        return value
    try:
        return float(value)
    except ValueError:
        raise EvaluationError(f"policy spec {text!r}: k_th {value!r} is not a number") from None


def _weight_value(text: str, value: str) -> float:
    try:
        return float(value)
    except ValueError:
        raise EvaluationError(f"policy spec {text!r}: energy weight {value!r} is not a number") from None


def _baseline(text: str, values: dict[str, Any]) -> PolicySpec:
    table_only = [k for k in ("weight", "table") if k in values]
    try:
        if values.get("kth") == "table":
            return table_spec(values.get("weight"), values.get("table"), values.get("controller", "corrected"))
        if table_only:
            raise EvaluationError(f"{' and '.join(table_only)} go with kth=table only")
        return baseline_spec(values.get("kth", 1.0), values.get("controller", "corrected"))
    except EvaluationError as exc:
        raise EvaluationError(f"policy spec {text!r}: {exc}") from None


BASELINE = SpecKind(
    name="baseline",
    options={"kth": _kth_value, "controller": lambda text, value: value, "weight": _weight_value,
             "table": lambda text, value: value},
    build=_baseline,
    usage=("expected baseline, baseline:kth=K, baseline:controller=LAW or baseline:controller=LAW,kth=K "
           f"(LAW one of {', '.join(CONTROLLER_LAWS)}), or baseline:kth=table[,weight=W][,table=PATH]"),
)
#: the one dispatch point of parse_policy: a spec text's kind -> how it is read (any other text is a model's path)
SPEC_KINDS: dict[str, SpecKind] = {kind.name: kind for kind in (BASELINE,)}


def spec_kind(text: str) -> SpecKind | None:
    """The kind of a spec text (``NAME`` or ``NAME:...`` with ``NAME`` in :data:`SPEC_KINDS`); None: a path."""
    return SPEC_KINDS.get(text.split(":", 1)[0]) if text else None


def parse_policy(text: str) -> PolicySpec:
    """A policy spec from the command line: ``baseline[:controller=LAW,kth=K]`` or a run folder / model ``.zip`` path.

    Only reads files (config.json); the model itself is checked by :func:`~.actors.check_policy`.
    """
    text = text.strip()
    if not text:
        raise EvaluationError("empty policy spec")
    kind = spec_kind(text)
    return learned_spec(Path(text)) if kind is None else kind.parse(text)


def split_policy_list(text: str) -> list[str]:
    """The comma list of ``--policies``, with a kind's own ``,OPTION=VALUE`` parts kept in its spec.

    ``baseline:controller=study,kth=0.8,runs/a`` -> ``["baseline:controller=study,kth=0.8", "runs/a"]``.
    """
    out: list[str] = []
    for token in (t.strip() for t in text.split(",")):
        if not token:
            continue
        kind = spec_kind(out[-1]) if out and ":" in out[-1] else None
        if kind is not None and token.startswith(tuple(f"{option}=" for option in kind.options)):
            out[-1] += "," + token
        else:
            out.append(token)
    return out


def parse_policies(text: str) -> list[PolicySpec]:
    """Every policy of a ``--policies`` list; a multi-seed root (``seeds.json``) stands for each of its seeds,
    labelled ``ROOT/seed_<N>`` (the group of the over-seeds statistics, :mod:`.over_seeds`).

    A seed is scored by its final model, ``model.zip`` (as the sweep's own summary does), so that its
    score rests on no choice made on any evaluation; a single run folder by ``best_model.zip`` first.
    """
    specs: list[PolicySpec] = []
    for token in split_policy_list(text):
        root = Path(token)
        if spec_kind(token) is None and is_seeds_root(root):
            specs += [replace(learned_spec(final_model(run)), label=run_label(run)) for run in seed_runs(root)]
        else:
            specs.append(parse_policy(token))
    return specs
