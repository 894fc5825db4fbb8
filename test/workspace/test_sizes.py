"""Sizes that read: no Python file of src/ or test/ (:data:`ROOTS`) over :data:`MAX_FILE_LINES` lines, no function
or method over :data:`MAX_FUNCTION_LINES` lines without a docstring.

A function's length runs from its ``def`` line (decorators excluded) to the last line of its body. The compiled
kernel modules (:data:`KERNEL_FILES`: numba code, kept in one file per kernel cache) are exempt from the file
length only; their functions are held to the function rule like any other. Generated or build directories
(:data:`SKIPPED_DIRS`) are not scanned.
"""
import ast

from capacity_testing import REPO

ROOTS = (REPO / 'src', REPO / 'test')
MAX_FILE_LINES = 700
MAX_FUNCTION_LINES = 80
KERNEL_FILES = {'_kernels.py', '_map_kernels.py'}
SKIPPED_DIRS = {'__pycache__', 'build', 'install', 'log', '.venv', 'generated'}


def _sources(root):
    """The .py files under ``root`` that are checked, sorted."""
    return sorted(p for p in root.rglob('*.py')
                  if not SKIPPED_DIRS & set(p.relative_to(root).parts[:-1])
                  and not any(part.endswith('.egg-info') for part in p.relative_to(root).parts))


def _long_functions(tree):
    """(name, first line, lines) of every function or method over MAX_FUNCTION_LINES without a docstring;
    a nested function or a method is named by its enclosing names (``Class.method``, ``outer.inner``)."""
    out = []

    def visit(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                name = prefix + child.name
                if not isinstance(child, ast.ClassDef):
                    lines = child.end_lineno - child.lineno + 1
                    if lines > MAX_FUNCTION_LINES and ast.get_docstring(child) is None:
                        out.append((name, child.lineno, lines))
                visit(child, name + '.')
            else:
                visit(child, prefix)

    visit(tree, '')
    return out


def oversized(*roots):
    """One line per file over MAX_FILE_LINES (kernel files aside) and per undocumented function over
    MAX_FUNCTION_LINES, in every .py file under ``roots`` (default :data:`ROOTS`)."""
    problems = []
    for root in roots or ROOTS:
        problems += _oversized_under(root)
    return problems


def _oversized_under(root):
    problems = []
    for path in _sources(root):
        text = path.read_text()
        rel = path.relative_to(root.parent)
        n = len(text.splitlines())
        if n > MAX_FILE_LINES and path.name not in KERNEL_FILES:
            problems.append(f'{rel}: {n} lines (at most {MAX_FILE_LINES})')
        for name, line, lines in _long_functions(ast.parse(text, str(path))):
            problems.append(f'{rel}:{line}: {name} has {lines} lines and no docstring '
                            f'(at most {MAX_FUNCTION_LINES} without one)')
    return problems


def test_no_source_file_or_undocumented_function_is_oversized():
    problems = oversized()
    assert not problems, 'split these where the pieces have names:\n' + '\n'.join(problems)


def test_the_check_counts_and_skips_as_documented(tmp_path):
    """The scan itself: file and function lengths counted from ``def`` to the end of the body, nested functions
    and methods seen, a docstring exempting a long function (not the functions inside it), kernel files exempt
    from the file length but not from the function rule, build directories skipped."""
    pkg = tmp_path / 'src' / 'probe' / 'probe'
    pkg.mkdir(parents=True)
    body = '\n'.join(f'    x{i} = {i}' for i in range(MAX_FUNCTION_LINES - 1))     # def + body = the limit
    (pkg / 'fits.py').write_text(f'def f():\n{body}\n\n\ndef g():\n    """Documented."""\n{body}\n    y = 0\n')
    (pkg / 'long.py').write_text(f'class C:\n    def m(self):\n    {body.replace(chr(10), chr(10) + "    ")}\n'
                                 f'        y = 0\n\n\ndef outer():\n'
                                 f'    """Documented: inner is not."""\n    def inner():\n    '
                                 f'{body.replace(chr(10), chr(10) + "    ")}\n        y = 0\n    return inner\n')
    (pkg / 'big.py').write_text('x = 0\n' * (MAX_FILE_LINES + 1))
    (pkg / '_kernels.py').write_text('x = 0\n' * (MAX_FILE_LINES + 1) + f'\n\ndef kernel():\n{body}\n    y = 0\n')
    (pkg / 'build').mkdir()
    (pkg / 'build' / 'big.py').write_text('x = 0\n' * (MAX_FILE_LINES + 1))
    problems = oversized(tmp_path / 'src')
    assert len(problems) == 4, problems
    n = MAX_FUNCTION_LINES + 1
    assert problems[0].startswith(f'src/probe/probe/_kernels.py:{MAX_FILE_LINES + 4}: kernel has {n} lines')
    assert problems[1].startswith(f'src/probe/probe/big.py: {MAX_FILE_LINES + 1} lines')
    assert problems[2].startswith(f'src/probe/probe/long.py:2: C.m has {n} lines')
    assert problems[3].startswith(f'src/probe/probe/long.py:{n + 6}: outer.inner has {n} lines')
