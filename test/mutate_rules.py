"""
Mutation check of the update rules: does every equation line have a test that fails without it.

For every statement of each rule's per-cell equations and kernels (the
functions of ``dyngrid_ros/core/rules/<rule>.py`` decorated ``@njit`` or
``@kernel``) that computes with an operator, make mutants one at a time:
flip the sign of its first operator (``+`` and ``-``, ``*`` and ``/``, a
unary minus dropped), and drop a term (the outermost operation replaced by
its left operand; an augmented assignment ``x += t`` left out). Each mutant
runs the rule tests of that rule (``-k <rule>``: :data:`TESTS`) on a copy of
the package whose kernels run as plain Python (so that nothing is compiled
per mutant); a mutant is *killed* when a
test fails. It prints every survivor and the share killed per rule::

    python test/mutate_rules.py                    # every rule
    python test/mutate_rules.py differential majority
    python test/mutate_rules.py evidence --only published_value

Not a test itself (pytest does not collect it): a figure for the README.
"""

from __future__ import annotations

import argparse
import ast
import copy
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile

REPO = Path(__file__).resolve().parents[1]
RULES = ('probabilistic', 'evidence', 'fuzzy', 'histogramic', 'differential', 'majority',
         'markov')
#: The rule tests a mutant runs: the paper's facts, the hand-worked equations and the
#: plain-Python reference of SPEC §3 (the other properties are slow as plain Python).
TESTS = ['test/core/test_rule_facts.py', 'test/core/test_rule_equations.py',
         'test/core/test_rule_properties.py::test_every_cell_follows_the_specs_equations',
         'test/core/test_rule_properties.py::test_every_cell_follows_the_specs_equations_seeded']
FLIP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult}
#: What imports numba when the kernels module is imported (not needed by plain Python).
JIT_AT_IMPORT = "if MODE == 'jit':\n    _jit()\n"
#: The kernels as plain Python: both decorators give the function itself.
PLAIN_KERNELS = """

def njit(function=None, **options):
    return (lambda f: f) if function is None else function


def kernel(signature, **options):
    def decorate(f):
        KERNELS[f'{f.__module__.rsplit(".", 1)[-1]}__{f.__name__}'] = (f, signature)
        return f
    return decorate
"""


def _decorated(function: ast.FunctionDef) -> bool:
    for d in function.decorator_list:
        name = d.func if isinstance(d, ast.Call) else d
        if isinstance(name, ast.Name) and name.id in ('njit', 'kernel'):
            return True
    return False


def _statements(tree: ast.Module) -> list[ast.stmt]:
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef) and _decorated(node):
            for stmt in ast.walk(node):
                if isinstance(stmt, (ast.Assign, ast.AugAssign, ast.Return)) and \
                        stmt.value is not None and any(
                            isinstance(n, (ast.BinOp, ast.UnaryOp)) for n in ast.walk(stmt.value)):
                    found.append(stmt)
    return found


def _mutants(stmt: ast.stmt) -> list[tuple[str, ast.stmt | None]]:
    """Give (what, the mutated statement or None to leave it out) for one statement."""
    out: list[tuple[str, ast.stmt | None]] = []
    flipped = copy.deepcopy(stmt)
    for node in ast.walk(flipped.value):
        if isinstance(node, ast.BinOp) and type(node.op) in FLIP:
            node.op = FLIP[type(node.op)]()
            out.append(('flip', flipped))
            break
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            parent = flipped
            _replace(parent, node, node.operand)
            out.append(('flip', flipped))
            break
    if isinstance(stmt, ast.AugAssign):
        out.append(('drop', None))
    else:
        dropped = copy.deepcopy(stmt)
        top = next((n for n in ast.walk(dropped.value) if isinstance(n, ast.BinOp)), None)
        if top is not None:
            _replace(dropped, top, top.left)
            out.append(('drop', dropped))
    return out


def _replace(root: ast.AST, old: ast.AST, new: ast.AST) -> None:
    for node in ast.walk(root):
        for field, value in ast.iter_fields(node):
            if value is old:
                setattr(node, field, new)
                return
            if isinstance(value, list):
                for i, item in enumerate(value):
                    if item is old:
                        value[i] = new
                        return


def _apply(source: str, stmt: ast.stmt, mutated: ast.stmt | None) -> str:
    lines = source.splitlines(keepends=True)
    indent = lines[stmt.lineno - 1][:stmt.col_offset]
    text = 'pass' if mutated is None else ast.unparse(mutated)
    return ''.join(lines[:stmt.lineno - 1] + [indent + text + '\n'] + lines[stmt.end_lineno:])


def _run_tests(package: Path, rule: str, timeout: float) -> bool:
    """Run the rule's tests on the copy; True if one failed or they hang (the mutant is killed)."""
    env = dict(os.environ, PYTHONPATH=str(package), CI='true', DYNGRID_KERNELS='jit')
    try:
        done = subprocess.run(
            [sys.executable, '-m', 'pytest', '-p', 'no:xdist', '-p', 'no:cacheprovider', '-x',
             '-q', '-k', rule, *TESTS], cwd=package, env=env, capture_output=True, text=True,
            timeout=timeout)
    except subprocess.TimeoutExpired:
        return True                     # the tests hang on it: caught, if not by an assertion
    if done.returncode not in (0, 1):
        raise SystemExit(f'mutate_rules: pytest could not run the tests of {rule}:\n'
                         + done.stdout[-2000:])
    return done.returncode == 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[1],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('rules', nargs='*', metavar='RULE',
                        help=f'rules to mutate (default: all of {", ".join(RULES)})')
    parser.add_argument('--only', metavar='TEXT', default='',
                        help='mutate only the statements whose first line holds TEXT')
    parser.add_argument('--timeout', type=float, default=600.0,
                        help='seconds a mutant may run its tests (default 600)')
    args = parser.parse_args(argv)
    unknown = sorted(set(args.rules) - set(RULES))
    if unknown:
        parser.error(f'unknown rule(s) {", ".join(unknown)}: expected some of {", ".join(RULES)}')
    args.rules = args.rules or list(RULES)
    with tempfile.TemporaryDirectory(prefix='dyngrid-mutants-') as tmp:
        package = Path(tmp)
        # The package, the tests and their settings: run there, the copy is what they import.
        shutil.copytree(REPO / 'dyngrid_ros', package / 'dyngrid_ros',
                        ignore=shutil.ignore_patterns('*.so', '__pycache__'))
        shutil.copytree(REPO / 'test', package / 'test',
                        ignore=shutil.ignore_patterns('__pycache__'))
        shutil.copy(REPO / 'pytest.ini', package / 'pytest.ini')
        kernels = package / 'dyngrid_ros' / 'core' / 'kernels.py'
        text = kernels.read_text()
        assert JIT_AT_IMPORT in text, f'{kernels}: no {JIT_AT_IMPORT!r} to leave out'
        kernels.write_text(text.replace(JIT_AT_IMPORT, '') + PLAIN_KERNELS)
        for rule in args.rules:
            assert not _run_tests(package, rule, args.timeout), \
                f'the tests of {rule} fail without a mutant'
        totals = [0, 0]
        for rule in args.rules:
            path = package / 'dyngrid_ros' / 'core' / 'rules' / f'{rule}.py'
            source = path.read_text()
            killed = total = 0
            for stmt in _statements(ast.parse(source)):
                if args.only not in source.splitlines()[stmt.lineno - 1]:
                    continue
                for what, mutated in _mutants(stmt):
                    path.write_text(_apply(source, stmt, mutated))
                    total += 1
                    try:
                        dead = _run_tests(package, rule, args.timeout)
                    finally:
                        path.write_text(source)
                    killed += dead
                    if not dead:
                        line = source.splitlines()[stmt.lineno - 1].strip()
                        print(f'  survived: {rule}.py:{stmt.lineno} {what}: {line}', flush=True)
            print(f'{rule}: {killed} of {total} mutants killed', flush=True)
            totals[0] += killed
            totals[1] += total
        share = totals[0] / totals[1] if totals[1] else 1.0
        print(f'all: {totals[0]} of {totals[1]} mutants killed ({100 * share:.0f} %)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
