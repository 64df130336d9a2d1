"""The node catalogue as Markdown, generated from the registry (for the README).

    python -m ebdt.runner.catalog README.md     # rewrite the block between the markers

The block sits between ``<!-- nodes:begin -->`` and ``<!-- nodes:end -->``; a test checks
that the README's block is what the registry generates, so the list never goes stale.
"""

from __future__ import annotations

import sys
from pathlib import Path

from ebdt.runner.node import NodeSpec, registry

BEGIN, END = "<!-- nodes:begin -->", "<!-- nodes:end -->"


def _kind(spec: NodeSpec) -> str:
    kind = "per-frame" if spec.per_frame else "whole"
    return kind + (", sink" if spec.sink else "")


def markdown_table(specs: dict[str, NodeSpec] | None = None) -> str:
    """One row per node: name, kind, input ports → output ports, parameters, summary."""
    specs = registry() if specs is None else specs
    rows = [
        "| node | kind | inputs (`?` optional) → outputs | parameters | what it does |",
        "|---|---|---|---|---|",
    ]
    for name, spec in specs.items():
        inputs = ", ".join(
            f"{p.name}{'?' if p.optional else ''}: {p.type_name}" for p in spec.inputs.values()
        )
        outputs = ", ".join(f"{p.name}: {p.type_name}" for p in spec.outputs.values())
        params = ", ".join(f"`{p}`" for p in spec.params) or "—"
        rows.append(
            f"| `{name}` | {_kind(spec)} | {inputs or '—'} → {outputs} | {params} | "
            f"{spec.doc.replace('|', '/')} |"
        )
    return "\n".join(rows)


def replace_block(text: str, table: str) -> str:
    """``text`` with the block between the markers replaced by ``table``."""
    head, sep, rest = text.partition(BEGIN)
    if not sep or END not in rest:
        raise ValueError(f"no {BEGIN} ... {END} block")
    return f"{head}{BEGIN}\n{table}\n{END}{rest.split(END, 1)[1]}"


def main(argv: list[str] | None = None) -> int:
    """Rewrite the node block of the Markdown files named on the command line."""
    for name in argv if argv is not None else sys.argv[1:]:
        path = Path(name)
        path.write_text(replace_block(path.read_text(), markdown_table()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
