"""One validation layer: the library raises its own exception types, all defined in its packages'
errors.py and all KinectnetErrors.

The walk reads the source (ast), so it sees every module without importing Mitsuba or Open3D.
"""
import ast
import builtins
import functools
import importlib
import inspect
from pathlib import Path

import pytest

from calib.errors import KinectnetError

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("calib", "scenes", "sim", "fusion", "hardware", "planner", "kinectnet")
BUILTINS_REPLACED = {"ValueError", "TypeError", "RuntimeError", "KeyError", "IndexError"}

# (module, function, builtin): raises where the builtin is the contract, each said so at the raise.
ALLOWED_BUILTIN_RAISES = {
    # PyUSB's backend interface: libusb1.py raises IndexError for a descriptor index that does not
    # exist, and usb.core.Configuration.__iter__ catches it to stop listing alternate settings.
    ("hardware/usb_emulator.py", "_alt_endpoints", "IndexError"),
    ("hardware/usb_emulator.py", "get_configuration_descriptor", "IndexError"),
    ("hardware/usb_emulator.py", "get_interface_descriptor", "IndexError"),
    ("hardware/usb_emulator.py", "get_endpoint_descriptor", "IndexError"),
    # raised and caught in the same try, with _alt_endpoints' IndexError, and turned into USBError
    ("hardware/usb_emulator.py", "set_interface_altsetting", "IndexError"),
    # json.loads' object_pairs_hook / parse_constant: the ValueError comes out of json.loads and
    # _read_device_json turns it into a RecordingError that names the file
    ("hardware/recording/device_json.py", "_refuse_duplicates", "ValueError"),
    ("hardware/recording/device_json.py", "_refuse_constant", "ValueError"),
    # doctor's checks: run_checks catches every exception and reports it as that check's line
    ("kinectnet/doctor.py", "_python", "RuntimeError"),
    ("kinectnet/doctor.py", "_mitsuba", "RuntimeError"),
    ("kinectnet/doctor.py", "_open3d", "RuntimeError"),
    ("kinectnet/doctor.py", "_numba", "RuntimeError"),
    ("kinectnet/doctor.py", "_pyusb", "RuntimeError"),
}

# (module, class): exception classes that live outside an errors.py, and why.
ALLOWED_EXCEPTION_CLASSES = {
    # a yaml.YAMLError by contract (safe_load documents it; parse_yaml_bytes catches YAMLError),
    # private to the loader and never out of calib.yaml_checks as itself: errors.py imports nothing
    ("calib/yaml_checks.py", "_DuplicateKey"),
}


@functools.cache
def _library_modules() -> tuple:
    return tuple((path.relative_to(ROOT).as_posix(), ast.parse(path.read_text(encoding="utf-8")))
                 for pkg in PACKAGES for path in sorted((ROOT / pkg).rglob("*.py")))


def _raised_name(node: ast.Raise) -> str | None:
    exc = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
    if isinstance(exc, ast.Name):
        return exc.id
    if isinstance(exc, ast.Attribute) and isinstance(exc.value, ast.Name) and exc.value.id == "builtins":
        return exc.attr
    return None


def builtin_raises():
    """(module, enclosing function, builtin, line) of every ``raise <builtin>(…)`` in the library."""
    found = []

    def walk(rel, node, func):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                walk(rel, child, child.name)
                continue
            if isinstance(child, ast.Raise) and child.exc is not None:
                name = _raised_name(child)
                if name in BUILTINS_REPLACED:
                    found.append((rel, func, name, child.lineno))
            walk(rel, child, func)
    for rel, tree in _library_modules():
        walk(rel, tree, "<module>")
    return found


_BUILTIN_EXCEPTIONS = {n for n, v in vars(builtins).items() if isinstance(v, type) and issubclass(v, BaseException)}


def _is_exception_base(base: ast.expr, known: set[str]) -> bool:
    """``known``: builtin exceptions, every errors.py's classes, the module's own exception classes;
    a dotted base (``yaml.YAMLError``) by its name (a dataclass such as PoseError is no exception)."""
    if isinstance(base, ast.Name):
        return base.id in known
    return isinstance(base, ast.Attribute) and (base.attr in _BUILTIN_EXCEPTIONS
                                                or base.attr.endswith(("Error", "Exception", "Warning")))


def exception_classes_outside_errors_py():
    """(module, class) of every exception class defined in a library module other than errors.py."""
    ours = {node.name for rel, tree in _library_modules() if rel.endswith("/errors.py")
            for node in ast.walk(tree) if isinstance(node, ast.ClassDef)}
    found = []
    for rel, tree in _library_modules():
        local = _BUILTIN_EXCEPTIONS | ours   # and this module's exception classes, so a subclass of one counts
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef) and any(_is_exception_base(b, local) for b in node.bases):
                local.add(node.name)
                if not rel.endswith("/errors.py"):
                    found.append((rel, node.name))
    return found


def test_no_builtin_raise_outside_the_allow_list():
    left = [r for r in builtin_raises() if r[:3] not in ALLOWED_BUILTIN_RAISES]
    assert not left, ("raise a type of the package's errors.py (subclassing the builtin where callers catch "
                      "it), or add the raise to ALLOWED_BUILTIN_RAISES saying why: "
                      + "; ".join(f"{m}:{line} {f}() raises {n}" for m, f, n, line in left))


def test_no_raise_of_the_bare_base_class():
    # a caller catches what went wrong by its type: KinectnetError itself says nothing
    bare = [(rel, node.lineno) for rel, tree in _library_modules() for node in ast.walk(tree)
            if isinstance(node, ast.Raise) and node.exc is not None and _raised_name(node) == "KinectnetError"]
    assert not bare, "raise a specific type of the package's errors.py: " + ", ".join(f"{m}:{n}" for m, n in bare)


def test_the_allow_list_has_no_stale_entries():
    seen = {r[:3] for r in builtin_raises()}
    assert ALLOWED_BUILTIN_RAISES <= seen, f"no longer raised: {sorted(ALLOWED_BUILTIN_RAISES - seen)}"


def test_exception_classes_live_in_errors_py():
    outside = set(exception_classes_outside_errors_py())
    assert outside <= ALLOWED_EXCEPTION_CLASSES, (
        f"exception classes outside an errors.py: {sorted(outside - ALLOWED_EXCEPTION_CLASSES)}")
    stale = {(m, c) for m, c in ALLOWED_EXCEPTION_CLASSES - outside if (ROOT / m).exists()}
    assert not stale, f"no longer defined there: {sorted(stale)}"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_every_errors_py_type_is_a_kinectnet_error(pkg):
    if not (ROOT / pkg / "errors.py").exists():
        pytest.skip(f"{pkg} has no errors.py")
    mod = importlib.import_module(f"{pkg}.errors")
    ours = [c for _, c in inspect.getmembers(mod, inspect.isclass)
            if c.__module__ == mod.__name__ and issubclass(c, BaseException)]
    assert ours, f"{pkg}.errors defines no exception"
    assert all(issubclass(c, KinectnetError) for c in ours), [c.__name__ for c in ours
                                                             if not issubclass(c, KinectnetError)]


def test_replacements_are_still_the_builtins_they_replace():
    """Callers' ``except ValueError`` / ``pytest.raises(TypeError)`` keep working."""
    from calib.errors import ArgumentError, ArgumentTypeError, ImageInputError, SettingError
    from scenes.errors import TargetError
    from sim.errors import SceneError, TextureTypeError
    for cls, builtin in ((ArgumentError, ValueError), (ArgumentTypeError, TypeError), (SettingError, ValueError),
                         (ImageInputError, ValueError), (TargetError, ValueError), (TextureTypeError, TypeError),
                         (TextureTypeError, SceneError)):
        assert issubclass(cls, builtin) and issubclass(cls, KinectnetError), (cls, builtin)
