"""``MODULE:NAME`` references to a user's robot, teleop device or policy class, resolved with a clear error.

A reference is a string so that a frozen config carries it to every Ray
actor and into MLflow's params; it is imported where it is used (on the node
that owns the robot), so the module must be importable there: installed, or in
``ray job submit --working-dir``.
"""

from __future__ import annotations

import importlib
import re
import types

_REF = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_][\w.]*$")


def check_reference(ref: str, what: str) -> str:
    """``ref`` when it reads ``package.module:name``; else a ValueError that says the form."""
    if not isinstance(ref, str) or not _REF.match(ref):
        raise ValueError(f"{what} {ref!r} is not a MODULE:NAME reference; write it as package.module:factory, "
                         "e.g. rapolicy_ray.envs:make_env")
    return ref


def resolve(ref: str, what: str):
    """The object ``ref`` names (a callable: a factory or a class); errors name the module or the missing name."""
    module_name, _, attr = check_reference(ref, what).partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as e:
        raise ValueError(f"{what} {ref!r}: module {module_name!r} cannot be imported ({e}); install it or put it "
                         "on PYTHONPATH (on a cluster: ray job submit --working-dir)") from e
    except Exception as e:  # noqa: BLE001 - the user's module failed while importing: named, in one line
        raise ValueError(f"{what} {ref!r}: importing module {module_name!r} raised {type(e).__name__}: {e}; "
                         "fix the module (python -c 'import " + module_name + "' shows the traceback)") from e
    obj = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            names = sorted(n for n, v in vars(module).items()
                           if not n.startswith("_") and callable(v) and not isinstance(v, types.ModuleType))
            raise ValueError(f"{what} {ref!r}: {module_name} has no {attr!r}; it defines "
                             f"{', '.join(names[:20]) or 'nothing public'}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ValueError(f"{what} {ref!r} names a {type(obj).__name__}, not a factory or class")
    return obj
