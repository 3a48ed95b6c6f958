"""Facts about the package read from its source files.

Importing ``setup.py`` would run ``setup()``; the tests parse it instead, or run it in a
child process with ``setup()`` replaced by a recorder (:func:`recorded_setup_kwargs`).
"""

import ast
import functools
import json
from pathlib import Path
import subprocess
import sys

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGE_NAME = 'uavbc_ros'


def _setup_module() -> ast.Module:
    return ast.parse((REPO_ROOT / 'setup.py').read_text(), filename='setup.py')


def setup_literal(name: str):
    """Return the literal value assigned to the top-level name ``name`` in setup.py."""
    for node in _setup_module().body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == name for t in node.targets):
            return ast.literal_eval(node.value)
    raise LookupError('setup.py assigns no literal to {}'.format(name))


def node_entry_points() -> dict:
    """Return ``NODE_ENTRY_POINTS`` of setup.py: executable name -> 'module:function'."""
    value = setup_literal('NODE_ENTRY_POINTS')
    assert isinstance(value, dict), 'NODE_ENTRY_POINTS must be a dict literal'
    return value


def setup_call_keywords() -> dict:
    """Return the keyword arguments of the ``setup(...)`` call as AST nodes."""
    for node in ast.walk(_setup_module()):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', None) == 'setup':
            return {kw.arg: kw.value for kw in node.keywords}
    raise LookupError('setup.py has no setup(...) call')


@functools.lru_cache(maxsize=None)
def recorded_setup_kwargs() -> dict:
    """Return the keyword arguments ``setup.py`` passes to ``setup()`` (JSON values).

    Run in a child process with ``setuptools.setup`` replaced by a recorder; once per test
    session.
    """
    code = (
        'import json, setuptools, sys\n'
        'captured = {}\n'
        'setuptools.setup = lambda **kw: captured.update(kw)\n'
        'sys.argv = ["setup.py"]\n'
        'exec(compile(open("setup.py").read(), "setup.py", "exec"), {"__name__": "__main__"})\n'
        'print(json.dumps(captured, default=str))\n')
    proc = subprocess.run([sys.executable, '-c', code], cwd=REPO_ROOT, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])
