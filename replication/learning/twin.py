"""The pure-Python twin of a jitted kernel, for equivalence tests and the speed baseline."""

from __future__ import annotations

import types


def python_twin(fn):
    """The pure-Python version of a jitted function: its ``py_func`` with every jitted helper of
    its own module that it calls replaced by that helper's ``py_func``, recursively the same
    code CPython runs when numba is disabled. A kernel compiled from a closure keeps its closure
    (the constants numba froze into it)."""
    g = dict(fn.py_func.__globals__)
    for name, obj in list(g.items()):
        if hasattr(obj, "py_func") and getattr(obj, "__module__", "") == fn.py_func.__module__:
            g[name] = obj.py_func
    return types.FunctionType(fn.py_func.__code__, g, fn.py_func.__name__,
                              closure=fn.py_func.__closure__)
