"""Sphinx configuration of the SwarmCB documentation (``make docs`` builds it into ``site/``).

Sphinx rather than MkDocs: the docstrings already cross-reference in reST roles (``:func:``, ``:class:``,
``:mod:``), which autodoc resolves and nitpicky mode checks, so a reference that does not resolve fails the
build; MyST reads the Markdown pages.  External libraries have no inventory offline: their names are not
checked (``nitpick_ignore_regex``).
"""

import os
import sys

sys.path.insert(0, os.path.abspath(".."))
sys.path.insert(0, os.path.abspath("_ext"))

project = "SwarmCB"
author = "the SwarmCB authors"
copyright = "2026, the SwarmCB authors"
extensions = ["myst_parser", "sphinx.ext.autodoc", "short_names"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["results/**", "_build", "site", "_ext"]
html_theme = "furo"
html_title = "SwarmCB"
myst_heading_anchors = 3
nitpicky = True
# Names outside the project (numpy, torch, gymnasium, PettingZoo, ...) and the typing module's: no offline
# inventory to resolve them against.
nitpick_ignore_regex = [
    (
        r"py:.*",
        r"(np|numpy|torch|gymnasium|pettingzoo|supersuit|matplotlib|tensordict|torchrl|ray|benchmarl|"
        r"stable_baselines3|momaland|mo_gymnasium|morl_baselines|collections|typing|dataclasses|pathlib|concurrent|argparse|nn|os)(\..*)?",
    ),
    (
        r"py:.*",
        r"(Any|Callable|Sequence|Mapping|Iterator|Path|Literal|NamedTuple|ndarray|Tensor|Box|Generator|"
        r"ParallelEnv|BaseParallelWrapper|VectorEnv|Env|Wrapper|ObservationWrapper|AutoresetMode|TaskClass|"
        r"Task|EnvBase|Composite|default_info_dict_reader|Module|optional|int|float|str|bool|dict|list|tuple|"
        r"None|object|type)",
    ),
    # Gymnasium's own attributes named in the envs' docstrings.
    (r"py:attr", r"(np_random_seed|render_mode|env|observation_space|action_space)"),
    # Private base classes shown by show-inheritance (private: not part of the documented API).
    (r"py:class", r"(.*\.)?_[A-Za-z]\w*"),
]
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "undoc-members": True, "show-inheritance": True, "ignore-module-all": True}
suppress_warnings = ["myst.header"]
autodoc_inherit_docstrings = False  # the base classes (Gymnasium, PettingZoo) document their own API
