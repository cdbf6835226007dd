"""Stage 5: the contracted graph → one self-contained PyTorch source file (jinja2 template).

The file imports torch only, names a submodule per node after its letter and label
(``self.K_3C2P``), and writes ``forward`` in topological order with the shape of every tensor.
"""

from __future__ import annotations

import keyword
import shlex
from dataclasses import dataclass
from typing import Any

import jinja2

from .errors import InternalError
from .escape import py_comment, py_docstring, py_identifier, py_string
from .ir import INPUT, OUTPUT, Edge, Graph, Node, edge_tag
from .pyfmt import WIDTH, call, literal, name_list
from .shapes import edge_output_shape, graph_cost, node_input_shape, shape_text
from .spec import SpecFile
from .version import __version__
from .writeback import spec_yaml


class Code(str):
    """Text that is already Python source: built here from escaped pieces, numbers and our own
    words. The template interpolates nothing else (see :func:`_only_code`)."""

    __slots__ = ()


def _only_code(value: Any) -> Any:
    """Jinja ``finalize``: refuse to write a plain string into the source unescaped."""
    if isinstance(value, Code) or (isinstance(value, int) and not isinstance(value, bool)):
        return value
    raise InternalError(f"unescaped {type(value).__name__} in the model template: {value!r}")


_ENV = jinja2.Environment(
    loader=jinja2.PackageLoader("spdnn_compiler", "templates"),
    trim_blocks=True,
    lstrip_blocks=True,
    keep_trailing_newline=True,
    undefined=jinja2.StrictUndefined,
    autoescape=False,
    finalize=_only_code,
)
_ENV.filters["comment"] = lambda text: Code(py_comment(str(text)))
_ENV.filters["docstring"] = lambda text: Code(py_docstring(str(text)))
SPEC_WIDTH = 88  # the embedded spec's lines stay within ruff's line length
_RESERVED = frozenset({"x", "out", "self", "torch", "nn", "l"})  # "l": ruff E741
TAKEN = frozenset({"torch", "F", "nn", "INPUT_SHAPE", "OUTPUT_SHAPE", "NODES", "EDGES", "SPEC"})
_ACTIVATION = {"relu": "nn.ReLU()", "sigmoid": "nn.Sigmoid()", "tanh": "nn.Tanh()", "linear": None}


@dataclass(frozen=True)
class Module:
    """One ``self.<attr> = nn.Sequential(...)`` block; ``comment`` is plain text."""

    attr: Code
    comment: str
    parts: tuple[Code, ...]


def class_name_problem(name: str) -> str | None:
    """Why ``name`` cannot name the emitted class, or None when it can."""
    if keyword.iskeyword(name):
        return "is a Python keyword"
    if name in TAKEN:
        return "is already a name in the emitted file"
    if not name.isascii() or not name.isidentifier():
        return "is not a Python identifier (ASCII letters, digits and '_')"
    return None


def attr_name(node: Node) -> str:
    """Submodule name: letter and label, ``K_3C2P``; the output layer is ``output_3C``."""
    return py_identifier(f"{node.name}_{node.label}")


def var_name(node: Node) -> str:
    """Variable holding a node's output in ``forward``: the lowercase letter."""
    if node.role == INPUT:
        return "x"
    if node.role == OUTPUT:
        return "out"
    name = node.name.lower()
    if name.isascii() and name.isidentifier() and (keyword.iskeyword(name) or name in _RESERVED):
        return f"{name}_"
    return py_identifier(name, _RESERVED)


def derived_base(node: Node) -> str:
    """Start of the names derived from a node's output (``l_unpool4``, ``n_in``): the lowercase
    letter even where the variable itself needs a ``_`` (``l_``); ``x_`` and ``out_`` stay, so
    that node X's names never meet the input's (``x_pool2``) nor output's (``out_in``)."""
    var = var_name(node)
    base = node.name.lower()
    if node.role == "layer" and var == f"{base}_" and base not in ("x", "out"):
        return base
    return var


def _shape_text(shape: tuple[int, ...] | None) -> str:
    """A tensor's shape in a comment: ``(N, 16, 40, 132)``."""
    return shape_text(shape, batched=True)


def _module(graph: Graph, node: Node) -> Module:
    """The layers of one node, from its kind's template (``templates/layers/``): conv or linear,
    batch norm, activation, dropout, each an ``nn`` module on its own line."""
    arriving = [edge_output_shape(graph, e) for e in graph.inputs_of(node.id)]
    in_shape = node_input_shape(node, arriving)
    assert node.shape is not None
    activation = _ACTIVATION[node.activation]
    text = _ENV.get_template(f"layers/{node.layer_kind.template}").render(
        inputs=in_shape[0],
        outputs=node.outputs,
        size=node.size,
        pad=node.size // 2,
        batch_norm=node.batch_norm,
        activation=Code(activation) if activation else None,
        dropout=Code(str(node.dropout)) if node.dropout > 0 else None,
    )
    parts = [_part(line) for line in text.splitlines() if line]
    where = "output layer" if node.role == OUTPUT else f"({node.label}, {node.distance})"
    nets = ", ".join(node.networks) if len(node.networks) <= 8 else f"{len(node.networks)} nets"
    comment = f"{where}: {nets} -> {_shape_text(node.shape)}"
    return Module(Code(attr_name(node)), comment, tuple(parts))


def _part(text: str) -> Code:
    """One ``nn`` module call of a block (written at 12 spaces, then a comma): on one line where
    it fits in ``WIDTH``, else one argument per line (ruff's magic trailing comma keeps it so)."""
    if 12 + len(text) + 1 <= WIDTH or "(" not in text:
        return Code(text)
    head, args = text.removesuffix(")").split("(", 1)
    lines = "".join(f"\n{' ' * 16}{arg.strip()}," for arg in args.split(","))
    return Code(f"{head}({lines}\n{' ' * 12})")


def _transition(graph: Graph, edge: Edge, src: str, base: str) -> tuple[str, str, list[str]] | None:
    """(variable, function, arguments) for the op on an edge; None when data passes unchanged.
    ``src`` is the source's variable, ``base`` the start of names derived from it."""
    k = edge.factor
    if edge.op == "none":
        return None
    var = f"{base}_{edge_tag(edge)}"
    if edge.op == "pool":
        return var, "F.max_pool2d" if edge.mode == "max" else "F.avg_pool2d", [src, str(k)]
    if edge.op == "unpool":
        if edge.mode == "repeat":  # value repeating (the paper's Fig 3) = nearest upsampling
            return var, "F.interpolate", [src, f"scale_factor={k}.0", 'mode="nearest"']
        args = [src, f"scale_factor={k}.0", 'mode="bilinear"', "align_corners=False"]
        return var, "F.interpolate", args
    if edge.op == "flatten":
        return f"{base}_flat", "torch.flatten", [src, "1"]
    shape = edge_output_shape(graph, edge)  # view: (units,) -> (C, H, W) at the target's pooling
    return f"{base}_map{shape[0]}", f"{src}.view", ["-1", *map(str, shape)]


def _forward(graph: Graph) -> list[str]:
    """Statements of ``forward``, each with the shape it produces; transitions shared per source."""
    lines: list[str] = []
    done: set[str] = set()
    for node in graph.nodes:
        if node.role == INPUT:
            continue
        inputs = []
        for edge in graph.inputs_of(node.id):
            origin = graph.node(edge.source)
            source = var_name(origin)
            step = _transition(graph, edge, source, derived_base(origin))
            if step is None:
                inputs.append(source)
                continue
            var, func, args = step
            if var not in done:
                done.add(var)
                lines.extend(call(var, func, args, 8, _shape_text(edge_output_shape(graph, edge))))
            inputs.append(var)
        target = var_name(node)
        assert node.shape is not None
        if len(inputs) > 1:
            arriving = [edge_output_shape(graph, e) for e in graph.inputs_of(node.id)]
            joined = _shape_text(node_input_shape(node, arriving))
            joined_var = f"{derived_base(node)}_in"
            lines.extend(call(joined_var, "torch.cat", [name_list(inputs, 12), "dim=1"], 8, joined))
            inputs = [joined_var]
        module = f"self.{attr_name(node)}"
        lines.extend(call(target, module, inputs[:1], 8, _shape_text(node.shape)))
    return lines


def _graph_rows(graph: Graph) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
    """The NODES and EDGES tables the emitted module carries, as plain tuples."""
    nodes = tuple(
        (
            n.name,
            n.label,
            n.distance,
            n.networks,
            n.shape or (),
            tuple((p.network, p.layer, p.id) for p in n.provenance),
        )
        for n in graph.nodes
    )
    edges = tuple((e.source, e.target, e.op, e.factor, e.mode) for e in graph.edges)
    return nodes, edges


def emit_model(
    graph: Graph,
    specs: list[SpecFile],
    *,
    class_name: str = "SPDNN",
    output_path: str = "model.py",
    options: str = "",
    separate_count: int | None = None,
) -> str:
    """Render the model source for a contracted graph with shapes.

    Names, ids, paths and ``options`` may hold any text: each reaches the source through the
    escaping function of its place (``escape.py``). ``class_name`` must pass
    :func:`class_name_problem` (the CLI checks it as a usage error).
    """
    problem = class_name_problem(class_name)
    if problem:
        raise ValueError(f"class name {class_name!r} {problem}")
    cost = graph_cost(graph)
    output = graph.node(OUTPUT)
    assert output.shape is not None
    networks = list(graph.node(INPUT).networks)
    node_rows, edge_rows = _graph_rows(graph)
    layer_count = sum(1 for n in graph.nodes if n.role != INPUT)
    forward = _forward(graph)
    nets = "network" if len(networks) == 1 else "networks"
    text = _ENV.get_template("model.py.j2").render(
        version=__version__,
        specs=specs,
        spec_plural=Code("" if len(specs) == 1 else "s"),
        regenerate=regenerate_lines([s.path for s in specs], output_path, options),
        class_name=Code(class_name),
        class_doc=Code(f"SPDNN model of {len(networks)} merged {nets} ({layer_count} layers)."),
        contracted_from=", ".join(networks) if len(networks) <= 8 else f"{len(networks)} networks",
        input_text=Code(_shape_text(graph.input_shape)),
        output_text=Code(_shape_text(output.shape)),
        input_shape_literal=Code(literal(graph.input_shape, 0)[0]),
        output_shape_literal=Code(literal(output.shape, 0)[0]),
        nodes_literal=[Code(line) for line in literal(node_rows, 0, prefix="NODES = ")],
        edges_literal=[Code(line) for line in literal(edge_rows, 0, prefix="EDGES = ")],
        modules=[_module(graph, n) for n in graph.nodes if n.role != INPUT],
        forward=[Code(line) for line in forward],
        uses_functional=any(" F." in line for line in forward),
        layer_count=layer_count,
        separate_count=separate_count if separate_count is not None else layer_count,
        params=Code(f"{cost.params:,}"),
        flops=Code(f"{cost.flops:,}"),
        spec_literal=Code(spec_literal(spec_yaml(graph, "merged", width=SPEC_WIDTH))),
    )
    return text


def regenerate_lines(paths: list[str], output_path: str, options: str) -> list[str]:
    """The ``spdnnc merge`` command that writes this file again, in lines of at most about
    ``WIDTH`` columns joined by `` \\``: every spec, ``-o`` and the options that change the
    output (``options`` is one text, kept whole on the last line)."""
    words = ["spdnnc", "merge", *map(shlex.quote, paths), "-o " + shlex.quote(output_path)]
    lines: list[str] = []
    line = ""
    for word in words:
        if line and len(line) + 1 + len(word) > WIDTH - 8:
            lines.append(line + " \\")
            line = "  " + word
        else:
            line = f"{line} {word}" if line else word
    if options and len(line) + len(options) > WIDTH - 6:
        lines.append(line + " \\")
        line = " " + options
    else:
        line += options
    return [*lines, line]


def spec_literal(text: str) -> str:
    """The ``SPEC`` constant's literal: a readable triple-quoted block when the text allows it
    (printable ASCII lines, no backslash or triple quote), else one escaped string."""
    lines = text.splitlines()
    if all(line.isascii() and line.isprintable() for line in lines) and not (
        "\\" in text or '"""' in text or text.endswith('"')
    ):
        return '"""\\\n' + text + '"""'
    return py_string(text)
