"""The import graph of the package: no module imports itself back through others.

import-linter's layers contract (``lint-imports``) keeps the imports running one way between the
subpackages; this keeps them acyclic between the modules inside each as well. grimp sees every
import, the ones inside functions too, so a circle is not hidden by deferring one of its imports.
"""

import grimp


def _circles(graph: grimp.ImportGraph) -> list[list[str]]:
    """Each circle as the modules along it, back to the first: for every direct import, the
    shortest chain back from the imported module to its importer; one circle per set of
    modules, sorted."""
    circles: dict[frozenset[str], list[str]] = {}
    for importer in sorted(graph.modules):
        for imported in sorted(graph.find_modules_directly_imported_by(importer)):
            back = graph.find_shortest_chain(importer=imported, imported=importer)
            if back:
                circle = [importer, *back]
                circles.setdefault(frozenset(circle), circle)
    return sorted(circles.values())


def test_circles_are_found():
    graph = grimp.ImportGraph()
    for m in ("p", "p.a", "p.b", "p.c", "p.d"):
        graph.add_module(m)
    graph.add_import(importer="p.a", imported="p.b")
    graph.add_import(importer="p.b", imported="p.c")
    graph.add_import(importer="p.c", imported="p.a")
    graph.add_import(importer="p.c", imported="p.d")
    assert _circles(graph) == [["p.a", "p.b", "p.c", "p.a"]]


def test_no_import_circles():
    circles = _circles(grimp.build_graph("impctl"))
    assert not circles, "import circles: " + "; ".join(" -> ".join(c) for c in circles)
