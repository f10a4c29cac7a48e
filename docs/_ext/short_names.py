"""Resolve a docstring's short cross-reference (``:class:`FlatSwarmEnv```, ``:meth:`SwarmSimulator.step```)
to the one documented object of the project whose full name ends with it.

The docstrings name objects of other modules by their short names, as a reader would; Sphinx's Python domain
only looks in the current module.  A short name that matches no object, or several, stays unresolved, so
nitpicky mode still fails on it.
"""

from sphinx.addnodes import pending_xref
from sphinx.util.nodes import make_refnode


def _resolve(app, env, node: pending_xref, contnode):
    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"].lstrip("~.")
    objects = env.get_domain("py").objects
    matches = [name for name in objects if name == target or name.endswith("." + target)]
    if not matches and "." in target:  # a package's re-export: swarm_env.SwarmConfig is swarm_env.config.SwarmConfig
        head, last = target.split(".")[0], target.split(".")[-1]
        matches = [name for name in objects if name.startswith(head + ".") and name.endswith("." + last)]
    if len(matches) != 1:
        return None
    entry = objects[matches[0]]
    return make_refnode(app.builder, node["refdoc"], entry.docname, entry.node_id, contnode, matches[0])


def setup(app):
    app.connect("missing-reference", _resolve)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
