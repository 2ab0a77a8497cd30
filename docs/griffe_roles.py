"""A griffe extension of the docs site (mkdocs.yml): the docstrings' Sphinx roles become links.

The docstrings name other objects as Sphinx does (``:func:`run_sweep```,
``:class:`~formation.run.Run```). mkdocstrings does not read those; this turns
each into a cross-reference that autorefs links when the target is on the
site and shows as code when it is not. A target without a package path is
looked up in the docstring's own module; ``~`` shows its last name only.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(?:func|class|mod|data|meth|attr|exc|obj|const):`(~?)([\w.]+)(\(\))?`")


def cross_references(text: str, module: str) -> str:
    """Return ``text`` with its Sphinx roles as optional autorefs cross-references.

    Parameters
    ----------
    text
        A docstring.
    module
        The path of the docstring's module (``"formation.sweep.run"``).

    Returns
    -------
    str
        The docstring, each role replaced by an ``<autoref>`` tag.
    """

    def one(m: re.Match[str]) -> str:
        tilde, target, _ = m.groups()
        full = target if target.split(".")[0] in {"formation", "numpy", "pandas"} else f"{module}.{target}"
        title = target.rsplit(".", 1)[-1] if tilde else target
        return f'<autoref identifier="{full}" optional><code>{title}</code></autoref>'

    return ROLE.sub(one, text)


class SphinxRoles(griffe.Extension):
    """Rewrite the Sphinx roles of every docstring as it is loaded."""

    def on_instance(self, *, node: Any, obj: griffe.Object, agent: Any, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = cross_references(obj.docstring.value, obj.module.path)
