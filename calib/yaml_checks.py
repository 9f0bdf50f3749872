"""Checks for hand-written YAML files: each failure a RigFileError naming the file, the key path,
what was expected and what was found. Shared by rig files and calibration files so both speak
the same way."""
from __future__ import annotations

import difflib
import functools
import math
import numbers as _numbers
import pickle

import numpy as np
import yaml

from calib.errors import RigFileError
from calib.memo import BoundedMemo, array_key


def join(key: str, sub) -> str:
    """The key path ``key.sub`` (``sub`` alone at the top level), for messages."""
    return f"{key}.{sub}" if key else str(sub)


def err(source: str, key: str, message: str) -> RigFileError:
    """A RigFileError saying ``source: key: message`` (``(top level)`` without a key)."""
    return RigFileError(f"{source}: {key or '(top level)'}: {message}")


def raising(error):
    """Decorator: the RigFileErrors these checks raise inside the function become ``error`` (a
    RigFileError subclass, e.g. CalibrationFileError), same message, so a loader raises one type."""
    def wrap(func):
        @functools.wraps(func)
        def wrapper(*args, **kwargs):
            try:
                return func(*args, **kwargs)
            except error:
                raise
            except RigFileError as e:
                raise error(str(e)) from e
        return wrapper
    return wrap


def describe(v) -> str:
    """What was found, in words, for error messages."""
    if v is None:
        return "null"
    if isinstance(v, (bool, np.bool_)):
        return f"the boolean {str(bool(v)).lower()}"
    if isinstance(v, str):
        return f"the string {v!r}"
    if isinstance(v, _numbers.Integral):
        return f"the integer {int(v)}"
    if isinstance(v, _numbers.Real):
        return f"the number {float(v)!r}"
    if isinstance(v, (list, tuple)):
        return f"a list of {len(v)} item{'s' if len(v) != 1 else ''}"
    if isinstance(v, dict):
        return f"a mapping with keys {[k for k in v]}"
    return f"a {type(v).__name__}"


def closest(key: str, allowed) -> str | None:
    """The allowed key a typo most likely meant: a prefix match first (``fx`` → ``fx_px``), else
    the most similar, ties going to the earlier key in the schema's order."""
    for a in allowed:
        if a.startswith(key) or key.startswith(a):
            return a
    best, best_score = None, 0.5
    for a in allowed:
        score = difflib.SequenceMatcher(None, key.lower(), a.lower()).ratio()
        if score > best_score:
            best, best_score = a, score
    return best


def check_keys(d: dict, source: str, key: str, required, optional=()) -> None:
    """Unknown keys first (a typo also shows up as a missing key), then missing ones."""
    allowed = tuple(required) + tuple(optional)
    for k in d:
        if k not in allowed:
            hint = ""
            if isinstance(k, str):
                close = closest(k, allowed)
                if close:
                    hint = f" (did you mean {close!r}?)"
            elif isinstance(k, (bool, int, float)) or k is None:
                hint = " (YAML read this key as a non-string; quote it)"
            raise err(source, join(key, k),
                       f"unknown key{hint}; allowed keys in {key or 'the top level'}: {', '.join(allowed)}")
    for k in required:
        if k not in d:
            raise err(source, join(key, k), f"required key is missing from {key or 'the top level'} "
                                               f"(expected keys: {', '.join(allowed)})")


def mapping(v, source: str, key: str, what: str) -> dict:
    """``v`` if it is a mapping, else a RigFileError naming ``source``, ``key`` and ``what`` it should hold."""
    if not isinstance(v, dict):
        raise err(source, key, f"expected a mapping ({what}), found {describe(v)}")
    return v


def number(v, source: str, key: str) -> float:
    """``v`` as a float if it is a real number (not a boolean), else a RigFileError (a quoted number gets a hint)."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, _numbers.Real):
        hint = ""
        if isinstance(v, str):
            try:
                float(v)
            except ValueError:
                pass
            else:
                hint = (" (YAML 1.1 reads an exponent without a decimal point, like 1e-5, as a "
                        "string: write 1.0e-5)" if "e" in v.lower() and "." not in v
                        else " (remove the quotes)")
        raise err(source, key, f"expected a number, found {describe(v)}{hint}")
    try:
        f = float(v)
    except OverflowError:
        f = math.inf
    if not math.isfinite(f):
        raise err(source, key, f"expected a finite number, found {v!r}")
    return f


def integer(v, source: str, key: str) -> int:
    """``v`` as an int if it is an integer (not a boolean), else a RigFileError."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, _numbers.Integral):
        raise err(source, key, f"expected an integer, found {describe(v)}")
    return int(v)


def numbers(v, n: int, source: str, key: str) -> list[float]:
    """``v`` as ``n`` floats if it is a list (or array) of ``n`` real numbers, else a RigFileError naming the item."""
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if not isinstance(v, (list, tuple)):
        raise err(source, key, f"expected a list of {n} numbers, found {describe(v)}")
    if len(v) != n:
        raise err(source, key, f"expected a list of {n} numbers, found a list of {len(v)}")
    return [number(x, source, f"{key}[{i}]") for i, x in enumerate(v)]


def optional_string(v, source: str, key: str) -> str | None:
    """``v`` if it is a string or None, else a RigFileError (values YAML reads as numbers must be quoted)."""
    if v is None or isinstance(v, str):
        return v
    raise err(source, key, f"expected a string or null, found {describe(v)} "
                            f"(quote values that YAML would read as numbers)")


def floats(values) -> list[float]:
    """Any array-like as a flat list of Python floats (for writing YAML)."""
    return [float(x) for x in np.asarray(values, dtype=np.float64).ravel()]


# --- transforms -----------------------------------------------------------------------------

# libyaml's parser where PyYAML's wheel has it: the same documents (the resolver and constructor
# are PyYAML's own either way), ten times faster than the pure-Python one (a calibration run
# reads its rig and calibration files at every stage, a long recording's index lists tens of
# thousands of files). A document it refuses is read again by the pure-Python parser, whose
# messages (problem, line, column) the errors quote.
class _DuplicateKey(yaml.YAMLError):
    """A mapping repeats a key (``safe_load`` would keep the last silently)."""


class _RefuseDuplicates:
    """Constructor mix-in: a mapping that repeats a key is refused while it is built, in the
    one parse (finding where, with the key's path, is left to :func:`check_duplicate_keys`)."""

    def construct_mapping(self, node, deep=False):
        """Build the mapping, raising _DuplicateKey at the first key that repeats."""
        seen = set()
        for k, _ in node.value:
            if isinstance(k, yaml.ScalarNode):
                if (k.tag, k.value) in seen:
                    raise _DuplicateKey(f"duplicate key {k.value!r} at line {k.start_mark.line + 1}")
                seen.add((k.tag, k.value))
        return super().construct_mapping(node, deep)


class _SafeLoader(_RefuseDuplicates, yaml.SafeLoader):
    pass


_C_SAFE_LOADER = (type("_CSafeLoader", (_RefuseDuplicates, yaml.CSafeLoader), {})
                  if hasattr(yaml, "CSafeLoader") else None)


def _with_c_parser(fn, text: str, plain=yaml.SafeLoader, fast=getattr(yaml, "CSafeLoader", None)):
    if fast is not None:
        try:
            return fn(text, Loader=fast)
        except _DuplicateKey:
            raise
        except yaml.YAMLError:
            pass
    return fn(text, Loader=plain)


#: libyaml's emitter where PyYAML has it: the same text as PyYAML's own for the project's
#: documents (a demo's 2.8 MB internal-capture index: the same bytes) 2.8 × faster, which a
#: capture folder's index and a long recording's kinectnet.yaml (tens of thousands of files) need.
SAFE_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def safe_dump(doc, **options) -> str:
    """``yaml.safe_dump(doc, **options)`` with libyaml's emitter where there is one
    (:data:`SAFE_DUMPER`)."""
    return yaml.dump(doc, Dumper=SAFE_DUMPER, **options)


#: Documents this process wrote with :func:`safe_dump_remembered`, by their text's BLAKE2b: the
#: next stage reading one back (a capture's index: the demo's internal capture index, 2.8 MB, took
#: 2.7 s to parse) gets a copy of the document instead of parsing the text again. A document is
#: kept only where parsing its text must give it back as it is — plain YAML types (mappings with
#: str keys, lists, str, int, float, bool, None) dumped in their own key order — and each is
#: ≈ 2 × its text's size.
_WRITTEN = BoundedMemo(4)


def _plain(doc) -> bool:
    """Whether ``doc`` holds nothing but mappings with str keys, lists, str, int, float, bool, None."""
    stack = [doc]
    while stack:
        x = stack.pop()
        t = type(x)
        if t is dict:
            if not all(type(k) is str for k in x):
                return False
            stack.extend(x.values())
        elif t is list:
            stack.extend(x)
        elif not (x is None or t in (str, int, float, bool)):
            return False
    return True


def _text_key(raw: bytes) -> bytes:
    return array_key(np.frombuffer(raw, dtype=np.uint8))


def safe_dump_remembered(doc, **options) -> str:
    """:func:`safe_dump`, and the document kept for :func:`parse_yaml_bytes` of the same text in
    this process (:data:`_WRITTEN`) where its text parses back to it: plain types
    (:func:`_plain`) and ``sort_keys=False``."""
    text = safe_dump(doc, **options)
    if options.get("sort_keys", True) is False and _plain(doc):
        _WRITTEN.put(_text_key(text.encode("utf-8")), pickle.dumps(doc, protocol=pickle.HIGHEST_PROTOCOL))
    return text


def forget_written_documents() -> None:
    """Forget the documents :func:`safe_dump_remembered` kept: the next read of any file parses it."""
    _WRITTEN.clear()


def safe_load(text: str):
    """``yaml.safe_load`` (libyaml's parser where there is one) that refuses a repeated key.

    Raises
    ------
    yaml.YAMLError
        Not YAML, or a mapping that repeats a key; :func:`parse_yaml_bytes` turns either into
        the caller's error, naming the file, the key path and the lines.
    """
    return _with_c_parser(yaml.load, text, _SafeLoader, _C_SAFE_LOADER)


def compose(text: str):
    """``yaml.compose`` with the safe loader (libyaml's where there is one): the node tree, with
    each node's line and column."""
    return _with_c_parser(yaml.compose, text)


def check_duplicate_keys(text: str, source: str) -> None:
    """``yaml.safe_load`` keeps the last of repeated keys silently (a repeated sensor name
    would drop a sensor): find them on the node tree first."""
    root = compose(text)
    stack = [(root, "")]
    while stack:
        node, key = stack.pop()
        if isinstance(node, yaml.MappingNode):
            seen = {}
            for k, v in node.value:
                label = k.value if isinstance(k, yaml.ScalarNode) else None
                sub = join(key, label if label is not None else "?")
                if label is not None:
                    if (k.tag, label) in seen:
                        raise err(source, sub, f"duplicate key: first at line {seen[(k.tag, label)]}, "
                                                f"again at line {k.start_mark.line + 1}")
                    seen[(k.tag, label)] = k.start_mark.line + 1
                stack.append((v, sub))
        elif isinstance(node, yaml.SequenceNode):
            stack.extend((v, f"{key}[{i}]") for i, v in enumerate(node.value))


def parse_yaml_bytes(raw: bytes, source: str, error=RigFileError):
    """The one reader of our YAML files (rig, calibration, layout and floor files, capture
    folders' indexes, recordings): UTF-8, YAML syntax (the line and column of a mistake), no
    repeated keys (the key's path and both lines).

    Parameters
    ----------
    raw : bytes
        The file's content.
    source : str
        The file, for messages.
    error : type of Exception
        What to raise; a :class:`RigFileError` from the checks becomes one with the same message.

    Returns
    -------
    (object, str)
        The document and its text.
    """
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise error(f"{source}: expected UTF-8 YAML text, found undecodable bytes at byte {e.start}") from e
    kept = _WRITTEN.get(_text_key(raw))
    if kept is not None:        # this process wrote this very text (safe_dump_remembered)
        return pickle.loads(kept), text
    try:
        try:
            data = safe_load(text)
        except _DuplicateKey:
            check_duplicate_keys(text, source)      # raises, naming the key's path and both lines
            raise
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(e, "problem", None) or str(e)
        context = getattr(e, "context", None)
        raise error(f"{source}: not valid YAML{where}: {problem}" + (f" ({context})" if context else "")) from e
    except RigFileError as e:
        if error is RigFileError or isinstance(e, error):
            raise
        raise error(str(e)) from e
    return data, text
