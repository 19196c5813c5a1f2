"""Sphinx configuration of the orv_gym documentation site (MyST Markdown, the furo theme).

Build it as CI does (every warning an error, every cross-reference checked):

    python -m sphinx -W --keep-going -n -b html docs docs/_build/html

Pages that show results take their tables and numbers from the result files
through the directives of ``docs/_ext/orv_docs.py``; the environment pages
render the env classes' docstrings.
"""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))
sys.path.insert(0, str(DOCS.parent))  # the checkout's orv_gym, also when it is not installed

import orv_gym  # noqa: E402

project = "orv_gym"
author = "The orv_gym developers"
copyright = "the orv_gym developers"
release = orv_gym.__version__
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "orv_docs",
]

source_suffix = {".md": "markdown"}
root_doc = "index"
# docs/results/ and docs/figures/ hold generated result files and images, not pages (the pages read them)
exclude_patterns = ["_build", "_ext", "results", "figures", "Thumbs.db", ".DS_Store"]

# every warning is an error in CI, and every cross-reference must resolve (-n)
nitpicky = True
# Without network access in CI there are no intersphinx inventories, so references to other projects'
# objects (numpy, Gymnasium, SB3, ...) cannot resolve; orv_gym's own references still must.
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|np|gymnasium|gym|stable_baselines3|sb3_contrib|torch|scipy|matplotlib|ray|optuna|"
               r"tqdm|yaml|numba|argparse|pathlib|collections|concurrent|multiprocessing|typing|types|dataclasses|"
               r"enum|os|io|subprocess|contextlib)(\..*)?"),
    (r"py:class", r"(Path|Figure|Axes|ArrayLike|NDArray|Callable|Sequence|Mapping|Iterable|Iterator|"
                  r"MutableMapping|Any|Generator|Namespace|ArgumentParser|VecEnv|BaseAlgorithm|BaseCallback|"
                  r"Env|Box|VectorEnv|Space|AutoresetMode|ndarray|dtype|generic)"),
    # the numba-compiled physics and kernels are not in the API reference (docs/model.md says what they compute)
    (r"py:.*", r"orv_gym\.(model\.(muscle|valves|arm|power_unit|system|initial)|integrate\.(?!reference\b)\w+|"
               r"envs\.kernel)(\..*)?"),
    # the env's run-time buffers are internal
    (r"py:.*", r"orv_gym\.envs\.buffers(\..*)?"),
    # private helpers named in docstrings are not documented (autodoc leaves out _names)
    (r"py:.*", r"(.*\.)?_[a-z].*"),
    # dataclass signatures keep their fields' annotations as strings (from __future__ import annotations), which
    # Sphinx splits at the commas inside brackets: 'tuple[Condition, ...]' -> "'tuple[Condition"
    (r"py:class", r"'.*|(tuple|dict|list)\[.*"),
    # Gymnasium's own attributes of an env, named in the envs' docstrings
    (r"py:attr", r"(np_random|np_random_seed|observation_space|action_space|render_mode|env|unwrapped)"),
]

myst_enable_extensions = ["colon_fence", "deflist", "dollarmath", "attrs_inline"]
# GitHub's heading anchors, so that links such as model.md#7-baseline-controller-6 work on GitHub and here
myst_heading_anchors = 4

autodoc_member_order = "bysource"
autodoc_typehints = "signature"
# the envs' reset/step/render would otherwise show Gymnasium's docstrings (Google style, not ours)
autodoc_inherit_docstrings = False
# a module's own members only: names it re-exports (its __all__) are documented where they are defined
autodoc_default_options = {"members": True, "undoc-members": True, "ignore-module-all": True,
                           "show-inheritance": False}

html_theme = "furo"
html_title = f"orv_gym {release}"
html_static_path: list[str] = []
