"""Regenerate generated/ from specs/paper (``make generated``); tests check it is fresh."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PAPER_SPECS = sorted(f"specs/paper/{p.name}" for p in (ROOT / "specs" / "paper").glob("*.yaml"))


def generated_files() -> dict[str, str]:
    """Relative path → expected text of every generated text file (paths relative to ROOT)."""
    sys.path.insert(0, str(ROOT))
    from spdnn_compiler.emit import emit_model
    from spdnn_compiler.graphjson import graph_json
    from spdnn_compiler.pipeline import compile_paths
    from spdnn_compiler.render import figures_for
    from spdnn_compiler.writeback import spec_yaml

    compiled = compile_paths([ROOT / p for p in PAPER_SPECS])
    # Paths in the header are repo-relative so the file does not depend on the checkout location.
    specs = [replace(s, path=rel) for rel, s in zip(PAPER_SPECS, compiled.specs, strict=True)]
    graph = compiled.merge.contracted
    return {
        "generated/model.py": emit_model(
            graph, specs, output_path="generated/model.py", separate_count=compiled.separate_layers
        ),
        "generated/graph.json": graph_json(graph),
        "generated/merged.yaml": spec_yaml(graph),
        "generated/contracted.dot": figures_for(compiled.merge, ["contracted"])[
            "contracted"
        ].source,
    }


def render_svg() -> None:
    """Draw generated/contracted.svg from generated/contracted.dot (needs Graphviz ``dot``)."""
    from spdnn_compiler.render.run import DOT_MISSING, find_dot, render_bytes

    dot = find_dot()
    if dot is None:
        raise SystemExit(DOT_MISSING)
    source = (ROOT / "generated" / "contracted.dot").read_text(encoding="utf-8")
    (ROOT / "generated" / "contracted.svg").write_bytes(render_bytes(source, "svg", dot))
    print("wrote generated/contracted.svg")


def main() -> None:
    """Write every generated file."""
    for rel, text in generated_files().items():
        path = ROOT / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        print(f"wrote {rel}")
    render_svg()


if __name__ == "__main__":
    main()
