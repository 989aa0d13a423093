"""Print which of smallctl's top-level parts import which, as import-linter's graph (grimp) sees
them: one line per part, with the parts it imports and, for each, how many (importing module,
imported module) pairs there are.

    .venv/bin/python tools/layer_graph.py        # or: make layers

With the layers contract of pyproject.toml kept, every arrow points down the layer order.
"""

from __future__ import annotations

import sys

import grimp


def top_parts(graph: grimp.ImportGraph, package: str) -> list[str]:
    """The modules and subpackages directly under ``package``."""
    return sorted(m for m in graph.modules if m.count(".") == package.count(".") + 1 and m.startswith(package + "."))


def main(package: str = "smallctl") -> None:
    graph = grimp.build_graph(package, cache_dir=None)
    parts = top_parts(graph, package)
    for importer in parts:
        inside = graph.find_descendants(importer) | {importer} if importer in graph.modules else {importer}
        counts: dict[str, int] = {}
        for module in inside:
            for imported in graph.find_modules_directly_imported_by(module):
                part = next((p for p in parts if imported == p or imported.startswith(p + ".")), None)
                if part is not None and part != importer:
                    counts[part] = counts.get(part, 0) + 1
        arrows = ", ".join(f"{part.rsplit('.', 1)[1]} ({n})" for part, n in sorted(counts.items()))
        print(f"{importer.rsplit('.', 1)[1]:>16} -> {arrows or '-'}")


if __name__ == "__main__":
    main(*sys.argv[1:])
