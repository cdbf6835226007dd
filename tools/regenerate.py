"""Regenerate generated/ from specs/paper (``make generated``); tests check it is fresh."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PAPER_SPECS = sorted(f"specs/paper/{p.name}" for p in (ROOT / "specs" / "paper").glob("*.yaml"))


def generated_files() -> dict[str, str]:
    """Relative path → expected text of every generated text file (paths relative to ROOT)."""
    sys.path.insert(0, str(ROOT))
    from spdnn_compiler.pipeline import compile_paths, merge_outputs
    from spdnn_compiler.render import contracted_dot

    compiled = compile_paths([ROOT / p for p in PAPER_SPECS])
    # Paths in the header are repo-relative so the file does not depend on the checkout location.
    made = merge_outputs(
        compiled, model_path="generated/model.py", shown_paths=PAPER_SPECS, figure=contracted_dot
    )
    assert made.dot is not None
    return {
        "generated/model.py": made.model,
        "generated/graph.json": made.graph_json,
        "generated/merged.yaml": made.spec_yaml,
        "generated/contracted.dot": made.dot,
    }


def render_svg() -> None:
    """Draw generated/contracted.svg from generated/contracted.dot (needs Graphviz ``dot``)."""
    from spdnn_compiler.fileio import write_atomic
    from spdnn_compiler.render.graphviz import DOT_MISSING, find_dot, render_bytes

    dot = find_dot()
    if dot is None:
        raise SystemExit(DOT_MISSING)
    source = (ROOT / "generated" / "contracted.dot").read_text(encoding="utf-8")
    write_atomic(ROOT / "generated" / "contracted.svg", render_bytes(source, "svg", dot))
    print("wrote generated/contracted.svg")


def main() -> None:
    """Write every generated file."""
    from spdnn_compiler.fileio import write_all

    files = generated_files()
    write_all({ROOT / rel: text for rel, text in files.items()})
    for rel in files:
        print(f"wrote {rel}")
    render_svg()


if __name__ == "__main__":
    main()
