"""Every parallel kernel runs inside `threads_for` (`treewind.kernels.threads`): a
region launched for a small problem costs more than its work, and with the other core
busy its join waits for a scheduler slice. The branch step's `tree_spin` ran outside it,
a region every step: a twig's 10,000 steps took 320 s instead of 13 s while the test
suite's other process ran (issue 35).

The check reads the source: each call of a `parallel=True` kernel outside
`treewind/kernels` must sit in a `with threads_for(...)` block of its function, or in a
function listed below (with the reason)."""

import ast
import re
from pathlib import Path

import treewind

PACKAGE = Path(treewind.__file__).resolve().parent

#: (module, function) -> why its parallel calls need no block of their own
EXEMPT = {
    ("physics/flip.py", "_grid_to_particles_and_advect"): "step() holds threads_for('g2p')",
    ("physics/particles.py", "reorder"): "FlipWind._reorder holds threads_for('gather_rows')",
    ("io/gltf_anim.py", "write_animated_glb"): "once a run, over every frame's joints",
    ("io/usd_skel.py", "define_skinned_trees"): "once a run, over every frame's joints",
}


def parallel_kernels() -> set[str]:
    names = set()
    for path in (PACKAGE / "kernels").glob("*.py"):
        text = path.read_text(encoding="utf-8")
        names |= set(re.findall(r"@njit\([^)]*parallel=True[^)]*\)\s*\ndef (\w+)", text))
    return names


def unguarded_calls() -> list[str]:
    kernels = parallel_kernels()
    found = []
    for path in PACKAGE.rglob("*.py"):
        module = path.relative_to(PACKAGE).as_posix()
        if module.startswith("kernels/"):
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for function in ast.walk(tree):
            if not isinstance(function, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            guarded = set()
            for node in ast.walk(function):
                if isinstance(node, ast.With) and any(
                    isinstance(item.context_expr, ast.Call)
                    and getattr(item.context_expr.func, "id", None) == "threads_for"
                    for item in node.items
                ):
                    guarded |= {id(n) for n in ast.walk(node)}
            for node in ast.walk(function):
                if (
                    isinstance(node, ast.Call)
                    and isinstance(node.func, ast.Name)
                    and node.func.id in kernels
                    and id(node) not in guarded
                    and (module, function.name) not in EXEMPT
                ):
                    found.append(f"{module}:{node.lineno}: {node.func.id} in {function.name}")
    return sorted(set(found))


def test_every_parallel_kernel_runs_inside_threads_for():
    assert parallel_kernels(), "no parallel kernel found: the pattern is out of date"
    assert unguarded_calls() == []
