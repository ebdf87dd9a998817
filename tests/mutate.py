"""A small mutation tester for the numerical modules, numba kernels included.

mutmut rewrites a module into trampolines that numba cannot compile, and a compiled mutant
costs a fresh compile of every kernel that uses it; so this driver mutates the *source text*
of one module at a time in a temporary copy of the package and runs a test selection against
the copy (``PYTHONPATH`` puts it before the editable install), by default with
``NUMBA_DISABLE_JIT=1`` (the kernels run as Python: the selection must use small arrays).
Nothing in ``src/`` is touched.

Operators (the kinds of the planted errors): ``+ <-> -``, ``* <-> /``, ``// -> /``,
``< <-> <=``, ``> <-> >=``, ``== <-> !=``, ``+= <-> -=``, ``min <-> max``, numeric constants
``+1``, ``-1`` and ``x1.5`` (``0`` -> ``1``), an index ``+1``/``-1``, a dropped term
(``a + b -> a``, ``a + b -> b``, ``a * b -> a``), a dropped unary minus, ``and <-> or``.
Docstrings, strings, annotations, decorators, ``except ImportError`` fallbacks (for other
numba versions) and lines marked ``pragma: no mutate`` are left alone; so are the LLVM
intrinsics when the kernels run as Python (they are replaced, below).

Under ``NUMBA_DISABLE_JIT=1`` the copy's LLVM intrinsics, which cannot run as Python
(``_horizon_bands._pow2_f32``, ``_horizon_kernels._ctz``), are replaced by their Python
equivalents.

Usage (from the repository root; see docs/testing.md for the selections)::

    nice -n 15 python tests/mutate.py methods/_relief_kernels.py \
        --tests "tests/test_shadows.py -k sweep" [--limit 60] [--seed 1] [--jit] \
        [--lines 80-200] [--json out.json]

A mutant is *killed* when the selection fails (or errors, or runs past the time limit:
three times the unmutated run, at least 30 s more), *survived* when it passes.
"""

from __future__ import annotations

import argparse
import ast
import io
import json
import os
import random
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tokenize
from dataclasses import asdict, dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "src" / "obscurance"

BINOP_SWAPS = {ast.Add: ("+", ["-"]), ast.Sub: ("-", ["+"]), ast.Mult: ("*", ["/"]),
               ast.Div: ("/", ["*"]), ast.FloorDiv: ("//", ["/"]), ast.Pow: ("**", ["*"])}
COMPARE_SWAPS = {ast.Lt: ("<", ["<="]), ast.LtE: ("<=", ["<"]), ast.Gt: (">", [">="]),
                 ast.GtE: (">=", [">"]), ast.Eq: ("==", ["!="]), ast.NotEq: ("!=", ["=="])}
AUG_SWAPS = {ast.Add: ("+=", ["-="]), ast.Sub: ("-=", ["+="]), ast.Mult: ("*=", ["/="]),
             ast.Div: ("/=", ["*="])}

_UNDER_NO_JIT = '\n\nif __import__("os").environ.get("NUMBA_DISABLE_JIT") == "1":  # the driver\'s copy\n'
#: Python equivalents of the LLVM intrinsics, appended to the copy's modules under no JIT
PYTHON_INTRINSICS = {
    "methods/_horizon_bands.py": _UNDER_NO_JIT + (
        "    def _pow2_f32(n):  # noqa: F811\n"
        "        return np.float32(2.0 ** int(n))\n"),
    "methods/_horizon_kernels.py": _UNDER_NO_JIT + (
        "    def _ctz(x):  # noqa: F811\n"
        "        x = int(x)\n"
        "        return (x & -x).bit_length() - 1\n"),
}


@dataclass
class Mutant:
    ident: int
    line: int
    kind: str
    before: str
    after: str
    start: int  # offsets into the source text
    end: int
    status: str = ""
    seconds: float = 0.0


def _offsets(source: str) -> list[int]:
    starts = [0]
    for line in source.splitlines(keepends=True):
        starts.append(starts[-1] + len(line))
    return starts


class _Finder(ast.NodeVisitor):
    """Collects (start, end, replacement, kind) edits of the source."""

    def __init__(self, source: str, compiled: bool = True) -> None:
        self.source = source
        self.compiled = compiled
        self.starts = _offsets(source)
        self.edits: list[tuple[int, int, str, str]] = []
        self.tokens = [t for t in tokenize.generate_tokens(io.StringIO(source).readline)
                       if t.type == tokenize.OP]
        self.skip_lines = {i + 1 for i, text in enumerate(source.splitlines())
                           if "pragma: no mutate" in text}

    def pos(self, line: int, col: int) -> int:
        # ast columns are UTF-8 byte offsets; the sources here are ASCII in code
        return self.starts[line - 1] + col

    def span(self, node: ast.AST) -> tuple[int, int]:
        return (self.pos(node.lineno, node.col_offset),  # type: ignore[attr-defined]
                self.pos(node.end_lineno, node.end_col_offset))  # type: ignore[attr-defined]

    def text(self, node: ast.AST) -> str:
        a, b = self.span(node)
        return self.source[a:b]

    def op_token(self, after: ast.AST, before: ast.AST, symbol: str) -> tuple[int, int] | None:
        lo = self.span(after)[1]
        hi = self.span(before)[0]
        for tok in self.tokens:
            at = self.pos(*tok.start)
            if lo <= at < hi and tok.string == symbol:
                return at, at + len(symbol)
        return None

    def add(self, start: int, end: int, new: str, kind: str, line: int) -> None:
        if line not in self.skip_lines:
            self.edits.append((start, end, new, kind))

    # -- what is never mutated
    def visit_FunctionDef(self, node: ast.FunctionDef) -> None:
        names = {getattr(d, "id", getattr(d, "attr", "")) for d in node.decorator_list}
        if "intrinsic" in names and not self.compiled:
            return  # replaced by its Python equivalent under NUMBA_DISABLE_JIT
        body = node.body
        if body and isinstance(body[0], ast.Expr) and isinstance(
                getattr(body[0], "value", None), ast.Constant):
            body = body[1:]  # the docstring
        for stmt in body:
            self.visit(stmt)
        for default in node.args.defaults + [d for d in node.args.kw_defaults if d]:
            self.visit(default)

    visit_AsyncFunctionDef = visit_FunctionDef  # type: ignore[assignment]

    def visit_ClassDef(self, node: ast.ClassDef) -> None:
        for stmt in node.body:
            if isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant):
                continue
            self.visit(stmt)

    def visit_AnnAssign(self, node: ast.AnnAssign) -> None:
        if node.value is not None:
            self.visit(node.value)

    def visit_If(self, node: ast.If) -> None:
        if isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            return
        self.generic_visit(node)

    def visit_ExceptHandler(self, node: ast.ExceptHandler) -> None:
        if isinstance(node.type, ast.Name) and node.type.id == "ImportError":
            return  # a fallback for another numba version: never runs here
        self.generic_visit(node)

    def visit_Import(self, node: ast.Import) -> None:
        return

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        return

    def visit_Raise(self, node: ast.Raise) -> None:
        return  # the error's message

    def visit_JoinedStr(self, node: ast.JoinedStr) -> None:
        return

    # -- the operators
    def visit_BinOp(self, node: ast.BinOp) -> None:
        swap = BINOP_SWAPS.get(type(node.op))
        if swap:
            symbol, news = swap
            at = self.op_token(node.left, node.right, symbol)
            if at:
                for new in news:
                    self.add(*at, new, f"{symbol} -> {new}", node.lineno)
        a, b = self.span(node)
        if isinstance(node.op, (ast.Add, ast.Sub)):
            self.add(a, b, f"({self.text(node.left)})", "dropped right term", node.lineno)
            if isinstance(node.op, ast.Add):
                self.add(a, b, f"({self.text(node.right)})", "dropped left term", node.lineno)
        elif isinstance(node.op, ast.Mult):
            self.add(a, b, f"({self.text(node.left)})", "dropped factor", node.lineno)
        self.generic_visit(node)

    def visit_AugAssign(self, node: ast.AugAssign) -> None:
        swap = AUG_SWAPS.get(type(node.op))
        if swap:
            symbol, news = swap
            at = self.op_token(node.target, node.value, symbol)
            if at:
                for new in news:
                    self.add(*at, new, f"{symbol} -> {new}", node.lineno)
        self.visit(node.value)

    def visit_Compare(self, node: ast.Compare) -> None:
        left: ast.AST = node.left
        for op, right in zip(node.ops, node.comparators):
            swap = COMPARE_SWAPS.get(type(op))
            if swap:
                symbol, news = swap
                at = self.op_token(left, right, symbol)
                if at:
                    for new in news:
                        self.add(*at, new, f"{symbol} -> {new}", node.lineno)
            left = right
        self.generic_visit(node)

    def visit_BoolOp(self, node: ast.BoolOp) -> None:
        old, new = ("and", "or") if isinstance(node.op, ast.And) else ("or", "and")
        for left, right in zip(node.values, node.values[1:]):
            lo, hi = self.span(left)[1], self.span(right)[0]
            gap = self.source[lo:hi]
            if gap.count(old) == 1:
                at = lo + gap.index(old)
                self.add(at, at + len(old), new, f"{old} -> {new}", node.lineno)
        self.generic_visit(node)

    def visit_UnaryOp(self, node: ast.UnaryOp) -> None:
        if isinstance(node.op, ast.USub) and not isinstance(node.operand, ast.Constant):
            a, b = self.span(node)
            self.add(a, b, f"({self.text(node.operand)})", "dropped minus", node.lineno)
        if isinstance(node.op, ast.Not):
            a, b = self.span(node)
            self.add(a, b, f"({self.text(node.operand)})", "dropped not", node.lineno)
        self.generic_visit(node)

    def visit_Call(self, node: ast.Call) -> None:
        func = node.func
        if isinstance(func, ast.Name) and func.id in ("min", "max"):
            new = "max" if func.id == "min" else "min"
            a, b = self.span(func)
            self.add(a, b, new, f"{func.id} -> {new}", node.lineno)
        self.generic_visit(node)

    def visit_Subscript(self, node: ast.Subscript) -> None:
        index = node.slice
        parts = index.elts if isinstance(index, ast.Tuple) else [index]
        for part in parts:
            if isinstance(part, (ast.Slice, ast.Constant)) or isinstance(
                    node.ctx, ast.Del):
                continue
            if isinstance(part, ast.Constant) and not isinstance(part.value, int):
                continue
            a, b = self.span(part)
            for delta in ("+ 1", "- 1"):
                self.add(a, b, f"({self.text(part)} {delta})", f"index {delta}", node.lineno)
        self.generic_visit(node)

    def visit_Constant(self, node: ast.Constant) -> None:
        value = node.value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return
        a, b = self.span(node)
        if isinstance(value, int):
            news = [repr(value + 1), repr(value - 1)] if value != 0 else ["1"]
        else:
            news = [repr(value + 1.0), repr(value - 1.0), repr(value * 1.5)] if value != 0 \
                else ["1.0"]
        for new in news:
            self.add(a, b, new, f"{value!r} -> {new}", node.lineno)


def find_mutants(source: str, compiled: bool = True) -> list[Mutant]:
    finder = _Finder(source, compiled)
    finder.visit(ast.parse(source))
    seen = set()
    mutants = []
    for start, end, new, kind in sorted(finder.edits):
        if (start, end, new) in seen or source[start:end] == new:
            continue
        seen.add((start, end, new))
        line = source.count("\n", 0, start) + 1
        mutants.append(Mutant(len(mutants), line, kind, source[start:end], new, start, end))
    return mutants


def mutated(source: str, mutant: Mutant) -> str:
    return source[:mutant.start] + mutant.after + source[mutant.end:]


def run_tests(copy: Path, tests: list[str], env: dict[str, str], timeout: float | None
              ) -> tuple[str, float]:
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                               "-p", "no:randomly", *tests], cwd=REPO, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - t0
    seconds = time.perf_counter() - t0
    if proc.returncode == 0:
        return "survived", seconds
    if proc.returncode == 1:
        return "killed", seconds
    tail = proc.stdout.decode(errors="replace").strip().splitlines()[-3:]
    return "error: " + " | ".join(tail)[:200], seconds


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("module", help="path under src/obscurance, e.g. methods/_relief_kernels.py")
    parser.add_argument("--tests", required=True, help="pytest arguments (one string)")
    parser.add_argument("--jit", action="store_true", help="compile the mutants (slow)")
    parser.add_argument("--limit", type=int, default=0, help="a random sample of this many")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--lines", default="", help="only mutants on lines A-B")
    parser.add_argument("--only", default="", help="only these mutant ids (comma-separated)")
    parser.add_argument("--json", default="", help="write the results here")
    args = parser.parse_args(argv)
    # stopped (kill PID): the running selection is killed and the copy removed
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))

    target = PACKAGE / args.module
    source = target.read_text(encoding="utf-8")
    mutants = find_mutants(source, compiled=args.jit)
    total = len(mutants)
    if args.lines:
        lo, hi = (int(x) for x in args.lines.split("-"))
        mutants = [m for m in mutants if lo <= m.line <= hi]
    if args.only:
        wanted = {int(x) for x in args.only.split(",")}
        mutants = [m for m in mutants if m.ident in wanted]
    if args.limit and len(mutants) > args.limit:
        mutants = sorted(random.Random(args.seed).sample(mutants, args.limit),
                         key=lambda m: m.ident)
    tests = shlex.split(args.tests)

    work = Path(tempfile.mkdtemp(prefix="obscurance-mutants-"))
    try:
        copy = work / "src" / "obscurance"
        shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
        env = dict(os.environ, PYTHONPATH=str(work / "src"), PYTHONDONTWRITEBYTECODE="1")
        compiled = "_jit import" in source or "njit(" in source
        if compiled:  # each mutant is a new cache key (kernel_cache): kept in the copy
            env["OBSCURANCE_CACHE_DIR"] = str(work / "cache")
        if not args.jit:
            env["NUMBA_DISABLE_JIT"] = "1"
            for name, patch in PYTHON_INTRINSICS.items():
                path = copy / name
                path.write_text(path.read_text(encoding="utf-8") + patch, encoding="utf-8")
        base = source + ("" if args.jit else PYTHON_INTRINSICS.get(args.module, ""))
        mutant_file = copy / args.module
        status, seconds = run_tests(copy, tests, env, None)
        print(f"{args.module}: {total} mutants, {len(mutants)} to run; the unmutated run: "
              f"{status} in {seconds:.1f} s", flush=True)
        if status != "survived":
            print("the selection fails without a mutant: fix it first", file=sys.stderr)
            return 2
        limit = max(3 * seconds, seconds + 30)
        for mutant in mutants:
            text = mutated(base, mutant)
            mutant_file.write_text(text, encoding="utf-8")
            if args.jit and compiled:
                shutil.rmtree(work / "cache", ignore_errors=True)
            mutant.status, mutant.seconds = run_tests(copy, tests, env, limit)
            mark = "  " if mutant.status != "survived" else "S "
            print(f"{mark}#{mutant.ident:<4} L{mutant.line:<4} {mutant.kind:<22} "
                  f"{mutant.before!r:.40} -> {mutant.after!r:.40}  {mutant.status} "
                  f"({mutant.seconds:.1f} s)", flush=True)
        mutant_file.write_text(base, encoding="utf-8")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    done = [m for m in mutants if m.status]
    killed = [m for m in done if m.status != "survived"]
    score = 100.0 * len(killed) / len(done) if done else 0.0
    print(f"{args.module}: {len(killed)} of {len(done)} killed ({score:.0f} %); "
          f"{total} mutants in the module")
    if args.json:
        Path(args.json).write_text(json.dumps({"module": args.module, "tests": args.tests,
                                               "total": total, "seed": args.seed,
                                               "mutants": [asdict(m) for m in done]}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
