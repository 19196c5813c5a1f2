"""The orv_gym documentation's own directives: pages generated from the code and from the result files.

One home per fact: a page that shows an environment's reference, the env
versions, a results table or a measured number reads it from where it is
made (the env docstrings, :mod:`orv_gym.versions`, ``INFO_KEYS``, the
evaluation's ``summary.md`` / ``over_seeds.json``, the benchmarks' JSON), so
rerunning the script that writes a result file updates every page that shows
it. Each directive records the file it reads, so ``sphinx-build`` rebuilds
the pages when the file changes.

Directives (MyST: ```` ```{name} argument ````):

``env-reference`` *dotted class*
    The class's docstring, which is Markdown (Gymnasium's style), parsed as
    MyST; checks that its Info section names every key of ``INFO_KEYS``.
``env-versions``
    The registered env versions (:data:`orv_gym.versions.VERSIONS`): ids,
    plant preset, solver method and summary.
``info-keys``
    Every info key in order, with the part of the info it belongs to.
``markdown-section`` *path* (``:heading:`` *text*)
    The section of a generated Markdown file under a heading (the whole
    file without its title when no heading is given), parsed as MyST.
``learned-results`` *path to over_seeds.json*
    The learned-control headline table (:func:`orv_gym.evaluation.headline.results_table`).
``scenario-table`` *evaluation folder* (``:columns:`` ``valve:group, ...``)
    Mean IAE / efficiency per experiment (nominal, randomized plants, each
    fault) of the columns' policies (:func:`orv_gym.evaluation.tables.scenario_table`):
    ``group`` is a seeds root of the folder's ``over_seeds.json`` (its median
    seed) or ``reference`` (the valve's reference baseline).
``env-changes``
    Every release's ``### Environments`` entry of ``CHANGELOG.md``.

Role ``{result}`` ``path:key.key[:format]``: one number from a JSON result file; a key
``name=value`` picks the element of a list whose ``name`` is ``value``.
"""

from __future__ import annotations

import importlib
import inspect
import json
import re
from pathlib import Path
from typing import Any

from docutils import nodes
from docutils.parsers.rst import directives
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective, SphinxRole

LOG = logging.getLogger(__name__)
REPO = Path(__file__).resolve().parents[2]


def _repo_file(directive_or_role: SphinxDirective | SphinxRole, relative: str) -> Path:
    """A file of the checkout, named relative to its root; recorded as a dependency of the page."""
    path = (REPO / relative).resolve()
    if not path.is_file():
        raise FileNotFoundError(f"{relative}: no such file in the checkout ({REPO})")
    directive_or_role.env.note_dependency(str(path))
    return path


class MarkdownDirective(SphinxDirective):
    """A directive whose output is Markdown text, parsed as MyST in the page."""

    def markdown(self) -> str:
        raise NotImplementedError

    def run(self) -> list[nodes.Node]:
        try:
            text = self.markdown()
        except Exception as exc:  # noqa: BLE001 - any failure is a build error naming the directive
            raise self.error(f"{self.name}: {exc}") from None
        container = nodes.container()
        self.state.nested_parse(StringList(text.splitlines(), source=self.get_source_info()[0]),
                                self.content_offset, container, match_titles=True)
        return container.children


def _import(dotted: str) -> Any:
    module, _, name = dotted.rpartition(".")
    return getattr(importlib.import_module(module), name)


def _info_section(doc: str) -> str:
    match = re.search(r"^## Info\n(.*?)(?=^## |\Z)", doc, flags=re.M | re.S)
    return match.group(1) if match else ""


class EnvReference(MarkdownDirective):
    """An environment's reference page from its class docstring."""

    required_arguments = 1

    def markdown(self) -> str:
        from orv_gym.envs import INFO_KEYS

        cls = _import(self.arguments[0])
        self.env.note_dependency(inspect.getsourcefile(cls) or "")
        doc = inspect.cleandoc(cls.__doc__ or "")
        if not doc:
            raise ValueError(f"{self.arguments[0]} has no docstring")
        documented = set(re.findall(r"`([a-z_0-9]+)`", _info_section(doc)))
        missing = [key for key in INFO_KEYS if key not in documented]
        if missing:
            raise ValueError(f"the Info section of {self.arguments[0]}'s docstring does not document the info "
                             f"keys {missing} (orv_gym.envs.INFO_KEYS)")
        # the docstring's first heading (the env's name and id) is the page's title
        return re.sub(r"^## ", "# ", doc, count=1)


class EnvVersions(MarkdownDirective):
    """The registered env versions, from orv_gym.versions."""

    def markdown(self) -> str:
        from orv_gym import ENV_IDS_BY_VERSION
        from orv_gym.versions import LATEST_VERSION, VERSIONS

        self.env.note_dependency(inspect.getsourcefile(importlib.import_module("orv_gym.versions")) or "")
        rows = ["| version | env ids | plant preset | solver method | rise placement | default tip masses (kg) "
                "| summary |", "|---|---|---|---|---|---|---|"]
        for name, version in VERSIONS.items():
            ids = ", ".join(f"`{i}`" for i in ENV_IDS_BY_VERSION[name].values())
            latest = " (latest)" if name == LATEST_VERSION else ""
            masses = "-".join(f"{m:g}" for m in version.mass_range_kg)
            rows.append(f"| {name}{latest} | {ids} | `{version.preset_name}` | `{version.solver_method}` "
                        f"| `{version.rise_placement}` | {masses} | {version.summary} |")
        return "\n".join(rows)


class InfoKeys(MarkdownDirective):
    """Every info key, in order, with its part of the info."""

    def markdown(self) -> str:
        from orv_gym.envs import info

        self.env.note_dependency(inspect.getsourcefile(info) or "")
        parts = [("per step", info.STEP_KEYS), ("the episode's task", info.TASK_KEYS),
                 ("the episode's randomization factors", info.RANDOMIZATION_KEYS),
                 ("the episode's fault draws", tuple(info.FAULT_NEUTRAL))]
        covered = [key for _, keys in parts for key in keys]
        if tuple(covered) != tuple(info.INFO_KEYS):
            raise ValueError("INFO_KEYS is not STEP_KEYS + TASK_KEYS + RANDOMIZATION_KEYS + FAULT_NEUTRAL")
        rows = ["| part | keys, in order |", "|---|---|"]
        rows += [f"| {part} | {', '.join(f'`{k}`' for k in keys)} |" for part, keys in parts]
        return "\n".join(rows)


def markdown_section(text: str, heading: str | None) -> str:
    """The body under ``heading`` (to the next heading of its level or above); without one, all but the title."""
    lines = text.splitlines()
    if heading is None:
        if lines and lines[0].startswith("# "):
            lines = lines[1:]
        return "\n".join(lines)
    for i, line in enumerate(lines):
        match = re.match(r"^(#+) (.*)$", line)
        if match and match.group(2).strip() == heading:
            level = len(match.group(1))
            body = []
            for later in lines[i + 1:]:
                m = re.match(r"^(#+) ", later)
                if m and len(m.group(1)) <= level:
                    break
                body.append(later)
            return "\n".join(body)
    found = [m.group(2) for m in (re.match(r"^(#+) (.*)$", x) for x in lines) if m]
    raise ValueError(f"no heading {heading!r}; the file's headings: {found}")


class MarkdownSection(MarkdownDirective):
    """A section of a generated Markdown file (an evaluation's summary.md, a benchmark's report)."""

    required_arguments = 1
    option_spec = {"heading": directives.unchanged, "demote": directives.nonnegative_int}

    def markdown(self) -> str:
        path = _repo_file(self, self.arguments[0])
        body = markdown_section(path.read_text(), self.options.get("heading"))
        demote = self.options.get("demote", 0)
        if demote:
            body = re.sub(r"^(#+) ", lambda m: "#" * (len(m.group(1)) + demote) + " ", body, flags=re.M)
        return body


class LearnedResults(MarkdownDirective):
    """The learned-control headline table from an over_seeds.json (env ids from the seeds roots' seeds.json)."""

    required_arguments = 1
    option_spec = {"models": directives.unchanged}

    def markdown(self) -> str:
        from orv_gym.evaluation.headline import results_table, trained_env_ids

        data = json.loads(_repo_file(self, self.arguments[0]).read_text())
        models = REPO / self.options.get("models", "agents/models")
        for g in data["groups"]:
            if (models / g["group"] / "seeds.json").is_file():
                self.env.note_dependency(str(models / g["group"] / "seeds.json"))
        return results_table(data, env_ids=trained_env_ids(data, models))


class ScenarioTable(MarkdownDirective):
    """Policies (median seeds, reference baselines) across the nominal plant, randomized plants and every fault."""

    required_arguments = 1
    option_spec = {"columns": directives.unchanged_required}

    def markdown(self) -> str:
        from orv_gym.evaluation.headline import read_over_seeds, read_result_rows
        from orv_gym.evaluation.tables import scenario_table

        folder = self.arguments[0].rstrip("/")
        rows = read_result_rows(_repo_file(self, f"{folder}/results.csv"))
        groups = {g["group"]: g for g in read_over_seeds(_repo_file(self, f"{folder}/over_seeds.json"))["groups"]}
        columns = []
        for item in (c.strip() for c in self.options["columns"].split(",")):
            valve, _, name = item.partition(":")
            if name == "reference":
                reference = next((g["reference"] for g in groups.values() if g["valve"] == valve), None)
                if reference is None:
                    raise ValueError(f"column {item!r}: no group on {valve!r} names a reference")
                header = f"{valve.upper()} {reference.replace('baseline:kth=', 'baseline, k_th ')}"
                columns.append((header, reference, valve))
            elif name.startswith("baseline:"):  # a baseline policy by its label (e.g. the per-task table)
                columns.append((f"{valve.upper()} {name.replace('baseline:kth=', 'baseline, k_th ')}", name, valve))
            elif name in groups:
                g = groups[name]
                columns.append((f"{valve.upper()} {name} (seed {g['median_seed']})", g["median_seed_policy"], valve))
            else:
                raise ValueError(f"column {item!r}: {name!r} is neither 'reference' nor a group of {sorted(groups)}")
        return scenario_table(rows, columns)


class EnvChanges(MarkdownDirective):
    """What each release changed in the envs: the ``### Environments`` entries of CHANGELOG.md, newest first."""

    def markdown(self) -> str:
        text = _repo_file(self, "CHANGELOG.md").read_text()
        out = []
        release = None
        lines = text.splitlines()
        for i, line in enumerate(lines):
            if line.startswith("## "):
                release = line[3:].strip()
            elif line.startswith("### Environments") and release is not None:
                body = markdown_section("\n".join(lines[i:]), line[4:].strip())
                out += [f"**{release}**: {line[4:].strip().removeprefix('Environments: ')}", "", body.strip(), ""]
        if not out:
            raise ValueError("CHANGELOG.md has no '### Environments' entry")
        return "\n".join(out).replace("](docs/", "](")


def lookup(data: Any, dotted: str) -> Any:
    """``data[k1][k2]...`` for ``dotted`` = ``k1.k2...``; an integer key indexes a list, ``name=value`` picks
    the list element whose ``name`` is ``value``."""
    for key in dotted.split("."):
        if isinstance(data, list) and "=" in key:
            name, _, value = key.partition("=")
            picked = [x for x in data if isinstance(x, dict) and str(x.get(name)) == value]
            if len(picked) != 1:
                raise KeyError(f"{len(picked)} elements with {name} = {value!r}")
            data = picked[0]
        elif isinstance(data, list):
            data = data[int(key)]
        elif key in data:
            data = data[key]
        else:
            raise KeyError(f"no key {key!r} (keys here: {sorted(data)[:20]})")
    return data


class ResultRole(SphinxRole):
    """``{result}`path:key.key:format```: a number from a JSON result file, formatted."""

    def run(self) -> tuple[list[nodes.Node], list[nodes.system_message]]:
        parts = self.text.split(":")
        if len(parts) not in (2, 3):
            msg = self.inliner.reporter.error(f"result role: expected path:key.key[:format], got {self.text!r}",
                                              line=self.lineno)
            return [], [msg]
        relative, dotted = parts[0], parts[1]
        spec = parts[2] if len(parts) == 3 else "g"
        try:
            value = lookup(json.loads(_repo_file(self, relative).read_text()), dotted)
            text = format(value, spec)
        except Exception as exc:  # noqa: BLE001 - a missing file or key is a build error naming it
            msg = self.inliner.reporter.error(f"result role {self.text!r}: {exc}", line=self.lineno)
            return [], [msg]
        return [nodes.Text(text)], []


def env_class_docstring(app: Sphinx, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """The env classes' docstrings are Markdown pages of their own: the API reference points to them."""
    pages = {"ORVArmEnv": "/environments/orv-arm", "MVSArmEnv": "/environments/mvs-arm"}
    if what == "class" and getattr(obj, "__name__", None) in pages and name.startswith("orv_gym."):
        lines[:] = [f"The environment; its reference (spaces, reward, start state, episode end, arguments, "
                    f"info keys) is :doc:`{pages[obj.__name__]}`."]


def resolve_reexport(app: Sphinx, env: Any, node: Any, contnode: nodes.Node) -> nodes.Node | None:
    """A Python reference to a name a package re-exports (``orv_gym.evaluation.run_job``, or ``RunConfig`` in
    ``orv_gym.training``'s docstring) resolves to where the object is defined and documented."""
    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"]
    candidates = [target]
    if node.get("py:module") and not target.startswith("orv_gym."):
        candidates.append(f"{node['py:module']}.{target}")
    for dotted in candidates:
        module, _, name = dotted.rpartition(".")
        if not module.startswith("orv_gym"):
            continue
        try:
            obj = getattr(importlib.import_module(module), name)
        except (ImportError, AttributeError, ValueError):
            continue
        home = getattr(obj, "__module__", None)
        qualname = getattr(obj, "__qualname__", name)
        if not home or f"{home}.{qualname}" == dotted:
            continue
        domain = env.get_domain("py")
        new = node.deepcopy()
        new["reftarget"] = f"{home}.{qualname}"
        resolved = domain.resolve_xref(env, node["refdoc"], app.builder, node["reftype"], new["reftarget"], new,
                                       contnode)
        if resolved is not None:
            return resolved
    return None


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("env-reference", EnvReference)
    app.add_directive("env-versions", EnvVersions)
    app.add_directive("info-keys", InfoKeys)
    app.add_directive("markdown-section", MarkdownSection)
    app.add_directive("learned-results", LearnedResults)
    app.add_directive("scenario-table", ScenarioTable)
    app.add_directive("env-changes", EnvChanges)
    app.add_role("result", ResultRole())
    app.connect("autodoc-process-docstring", env_class_docstring)
    app.connect("missing-reference", resolve_reexport)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
