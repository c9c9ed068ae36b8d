"""How large the product code is (prints a table): lines, modules, docstring share, long lines, largest functions.

    python bench/code_size.py [--top 10]

Counts every ``.py`` file of kitbase, kittiprep, semidepth and pipelines: physical lines, lines
inside docstrings (module, class and function; by :mod:`ast`), lines longer than 120
characters, and the functions with the most lines and the most parameters.
"""

from __future__ import annotations

import argparse
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("kitbase", "kittiprep", "semidepth", "pipelines")


def measure(path: Path) -> dict:
    text = path.read_text()
    tree = ast.parse(text)
    doc_lines, functions = 0, []
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(getattr(body[0], "value", None), ast.Constant):
                if isinstance(body[0].value.value, str):
                    doc_lines += body[0].end_lineno - body[0].lineno + 1
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            a = node.args
            params = (
                len(a.posonlyargs)
                + len(a.args)
                + len(a.kwonlyargs)
                - (1 if a.args and a.args[0].arg in ("self", "cls") else 0)
            )
            functions.append((node.end_lineno - node.lineno + 1, params, f"{path.relative_to(ROOT)}:{node.name}"))
    lines = text.splitlines()
    return {"lines": len(lines), "doc": doc_lines, "long": sum(len(x) > 120 for x in lines), "functions": functions}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--top", type=int, default=8)
    args = p.parse_args()
    print("| package | modules | lines | docstring lines | lines > 120 |\n| --- | ---: | ---: | ---: | ---: |")
    total, funcs = {"modules": 0, "lines": 0, "doc": 0, "long": 0}, []
    for pkg in PACKAGES + ("semidepth/train", "semidepth/evaluation"):
        files = sorted((ROOT / pkg).rglob("*.py"))
        m = [measure(f) for f in files]
        row = {"modules": len(files), **{k: sum(x[k] for x in m) for k in ("lines", "doc", "long")}}
        print(
            f"| {pkg} | {row['modules']} | {row['lines']} | {row['doc']} ({row['doc'] / row['lines']:.0%}) | {row['long']} |"
        )
        if pkg in PACKAGES:
            total = {k: total[k] + row[k] for k in total}
            funcs += [f for x in m for f in x["functions"]]
    print(
        f"| **product** | {total['modules']} | {total['lines']} | {total['doc']} ({total['doc'] / total['lines']:.0%}) "
        f"| {total['long']} |"
    )
    print(
        f"\nLargest functions: {', '.join(f'{n} ({ln} lines)' for ln, _, n in sorted(funcs, reverse=True)[: args.top])}"
    )
    wide = sorted(funcs, key=lambda f: -f[1])
    print(
        f"Most parameters: {', '.join(f'{n} ({k})' for _, k, n in wide[: args.top])}; "
        f"functions with more than 6: {sum(f[1] > 6 for f in funcs)}"
    )


if __name__ == "__main__":
    main()
