"""Argument checks of the whole public API: convert or refuse, never reinterpret.

Every public call (Simulation, SceneBuilder and Scene, the builders, ``peclet.dem.run``,
the analysis functions) checks its arguments with the functions here before anything
reaches the compiled core, so one rule holds everywhere and one message says it:

* a wrong type or dtype is a ``TypeError``: bool, complex, object and str are refused
  rather than read as numbers (``True`` is not 1.0, ``"2"`` is not 2);
* a wrong shape, length or value is a ``ValueError``; an index of something that does not
  exist (a node, a root, a wall, a grain) is an ``IndexError``;
* the core computes in float32, so a value float32 cannot hold is refused rather than
  rounded to infinity, and a positive value that rounds to 0 is refused where 0 would
  mean something else;
* every message names the argument, what it got and what was expected.

The CSG encoding's layout (INTS_PER_NODE ints and REALS_PER_NODE reals a node, upstream's)
is checked here too, because both the geometry module and ``add_analytic_wall`` take it.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

#: the largest magnitude and the smallest normal magnitude float32 holds: the core's range
F32_MAX = float(np.finfo(np.float32).max)
F32_TINY = float(np.finfo(np.float32).tiny)

#: a CSG node is [kind, left, right] in the ints and 16 reals (8 parameters, translation,
#: quaternion, scale); upstream's layout, so encoded trees are portable
INTS_PER_NODE = 3
REALS_PER_NODE = 16


# -- scalars ----------------------------------------------------------------------------------

def real_number(name: str, value: Any) -> float:
    """``value`` as a float if it is a real number (bool, complex and str refused)."""
    if type(value) is not float and (isinstance(value, (bool, np.bool_)) or
                                     not isinstance(value, (numbers.Real, np.number))):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    return float(value)


def finite_float(name: str, value: Any, *, minimum: float | None = None, maximum: float | None = None,
                 strict_minimum: bool = False) -> float:
    """A finite real number within [minimum, maximum] (or (minimum, ...) if strict) that
    float32 holds; with a strict minimum it must stay above it once rounded to float32."""
    v = real_number(name, value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    if abs(v) > F32_MAX:
        raise ValueError(f"{name} = {v} does not fit in float32 (|{name}| <= {F32_MAX:.4g} expected)")
    if minimum is not None and (v <= minimum if strict_minimum else v < minimum):
        raise ValueError(f"{name} must be {'>' if strict_minimum else '>='} {minimum}, got {v}")
    if strict_minimum and minimum is not None and not float(np.float32(v)) > minimum:
        raise ValueError(f"{name} = {v} rounds to {float(np.float32(v))} in float32; "
                         f"a value > {minimum} is expected")
    if maximum is not None and v > maximum:
        raise ValueError(f"{name} must be <= {maximum}, got {v}")
    return v


def float_or_infinity(name: str, value: Any) -> float:
    """A real number that is not NaN; an infinity stands for "no limit"."""
    v = real_number(name, value)
    if math.isnan(v):
        raise ValueError(f"{name} must not be NaN")
    return v


def whole_number(name: str, value: Any, *, minimum: int | None = None, maximum: int | None = None) -> int:
    """An integer (bool and float refused) within [minimum, maximum]."""
    if type(value) is not int and (isinstance(value, (bool, np.bool_)) or
                                   not isinstance(value, (numbers.Integral, np.integer))):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__}")
    v = int(value)
    if minimum is not None and v < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {v}")
    if maximum is not None and v > maximum:
        raise ValueError(f"{name} must be <= {maximum}, got {v}")
    return v


def index(name: str, value: Any, count: int, context: str) -> int:
    """An integer in [0, count): the index of something that exists. ``context`` says what
    there is, for the message ("3 walls", "the tree has 5 nodes")."""
    i = whole_number(name, value)
    if not 0 <= i < count:
        raise IndexError(f"{name} {i} does not exist ({context})")
    return i


def flag(name: str, value: Any) -> bool:
    """True or False (or the integers 1 and 0)."""
    if not isinstance(value, (bool, np.bool_, int, np.integer)) or int(value) not in (0, 1):
        raise TypeError(f"{name} must be True or False, got {value!r}")
    return bool(value)


# -- vectors ----------------------------------------------------------------------------------

def _as_array(name: str, value: Any, what: str) -> np.ndarray:
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be {what}, got a string")
    try:
        return np.asarray(value)
    except Exception as exc:  # noqa: BLE001 - ragged or unconvertible input is the caller's error
        raise TypeError(f"{name} must be {what} ({exc})") from exc


def to_float32(name: str, arr: np.ndarray, *, allow_nonfinite: bool = False) -> np.ndarray:
    """C-contiguous float32 version of a real array (no copy if it already is one),
    refusing values float32 cannot hold rather than rounding them to infinity, and
    non-finite values unless ``allow_nonfinite``."""
    if arr.dtype.kind == "f" and arr.dtype.itemsize > 4 and arr.size:
        big = np.isfinite(arr) & (np.abs(arr) > F32_MAX)
        if big.any():
            at = tuple(int(i) for i in np.argwhere(big)[0])
            raise ValueError(f"{name} value {arr[at]} at index {at} does not fit in float32 "
                             f"(it overflows float32: |value| <= {F32_MAX:.4g} expected)")
    out = np.ascontiguousarray(arr, dtype=np.float32)   # any integer is within float32's range
    if not allow_nonfinite and out.size and not np.isfinite(out).all():
        at = tuple(int(i) for i in np.argwhere(~np.isfinite(out))[0])
        raise ValueError(f"{name} holds a non-finite value {out[at]} at index {at} (finite values expected)")
    return out


_FLOAT = frozenset((float,))
_FLOAT_OR_INT = frozenset((float, int))


def float_vector(name: str, value: Any, length: int) -> tuple[float, ...]:
    """A sequence of `length` finite floats that fit in float32 (bool, complex, object and
    str refused with TypeError, a wrong length with ValueError)."""
    if type(value) in (tuple, list) and len(value) == length:
        # the common case, a few plain numbers, decided without numpy and with C-level
        # loops (a per-step control call runs this three times); anything else, or a value
        # to refuse, takes the numpy path and its messages
        kinds = set(map(type, value))
        if kinds <= _FLOAT or (kinds <= _FLOAT_OR_INT and all(
                -2**63 <= x < 2**63 for x in value if type(x) is int)):
            out = tuple(map(float, value))
            # a NaN or an infinity makes the sum NaN or infinite; a sum that is merely too
            # big for float32 takes the numpy path, which decides value by value
            if sum(map(abs, out)) <= F32_MAX:
                return out
    arr = _as_array(name, value, f"{length} real numbers")
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"{name} must be {length} real numbers, got dtype {arr.dtype}: {value!r}")
    if arr.shape != (length,):
        raise ValueError(f"{name} must be {length} real numbers, got shape {arr.shape}: {value!r}")
    to_float32(name, arr)
    return tuple(float(x) for x in arr)


def unit_quaternion(name: str, value: Any) -> tuple[float, float, float, float]:
    """A rotation quaternion (x, y, z, w), normalised; a (near) zero one is refused."""
    q = float_vector(name, value, 4)
    n = math.hypot(*q)  # no overflow or underflow in the squares
    if not n > 1e-12:
        raise ValueError(f"{name} (x, y, z, w) must be a non-zero quaternion, got {value!r}")
    # c / n for each c, looped in C
    return tuple(map(n.__rtruediv__, q))  # type: ignore[return-value]


# -- arrays -----------------------------------------------------------------------------------

def _shape_text(shape: tuple[int | None, ...]) -> str:
    return "(" + ", ".join("N" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


def _has_shape(arr: np.ndarray, shape: tuple[int | None, ...]) -> bool:
    return arr.ndim == len(shape) and all(s is None or s == a for s, a in zip(shape, arr.shape))


def float_array(name: str, value: Any, shape: tuple[int | None, ...], *, dtype=np.float32,
                allow_nonfinite: bool = False, hint: str = "") -> np.ndarray:
    """A C-contiguous array of `dtype` with the given shape (None = any length).

    Real numeric input is converted; booleans, complex, object and string arrays are
    refused rather than reinterpreted, and so are values float32 cannot hold. `hint` is
    appended to a shape error.
    """
    arr = _as_array(name, value, "an array of real numbers")
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"{name} must hold real numbers, got dtype {arr.dtype}")
    if not _has_shape(arr, shape):
        raise ValueError(f"{name} must have shape {_shape_text(shape)}, got {arr.shape}{hint}")
    if np.dtype(dtype) == np.float32:
        return to_float32(name, arr, allow_nonfinite=allow_nonfinite)
    out = np.ascontiguousarray(arr, dtype=dtype)
    if not allow_nonfinite and out.size and not np.isfinite(out).all():
        at = tuple(int(i) for i in np.argwhere(~np.isfinite(out))[0])
        raise ValueError(f"{name} holds a non-finite value {out[at]} at index {at} (finite values expected)")
    return out


def int_array(name: str, value: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    """A C-contiguous int32 array of the given shape (None = any length) from integers."""
    arr = _as_array(name, value, "an integer array")
    if arr.dtype.kind not in "iu":
        raise TypeError(f"{name} must be an integer array, got dtype {arr.dtype}")
    if not _has_shape(arr, shape):
        raise ValueError(f"{name} must have shape {_shape_text(shape)}, got {arr.shape}")
    if arr.size and (arr.min() < np.iinfo(np.int32).min or arr.max() > np.iinfo(np.int32).max):
        raise ValueError(f"{name} holds values outside the int32 range")
    return np.ascontiguousarray(arr, dtype=np.int32)


def at_least(name: str, values: np.ndarray, minimum: float, *, strict: bool, what: str = "grain") -> None:
    """Every entry of a per-grain array is >= minimum (> if strict); the message names the
    first one that is not."""
    bad = values <= minimum if strict else values < minimum
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name} must be {'>' if strict else '>='} {minimum}, got {float(values[i])} for {what} {i}")


# -- the CSG encoding ---------------------------------------------------------------------------

def node_arrays(node_ints: Any, node_reals: Any) -> tuple[np.ndarray, np.ndarray]:
    """(int32, float32) copies of an encoded tree: INTS_PER_NODE ints and REALS_PER_NODE
    reals a node. Non-finite reals pass: the compiler names the node and the slot."""
    ni = _as_array("node_ints", node_ints, "an integer array")
    if ni.dtype.kind not in "iu":
        raise TypeError(f"node_ints must be an integer array, got dtype {ni.dtype}")
    if ni.ndim != 1:
        raise ValueError(f"node_ints must be a 1-D array ({INTS_PER_NODE} values per node), got shape {ni.shape}")
    if ni.size == 0:
        raise ValueError("node_ints is empty: the tree has no nodes")
    if ni.size % INTS_PER_NODE:
        raise ValueError(f"node_ints must hold {INTS_PER_NODE} values per node [kind, left, right], "
                         f"got {ni.size} values")
    ni = int_array("node_ints", ni, (None,))
    nr = _as_array("node_reals", node_reals, "an array of real numbers")
    if nr.dtype.kind not in "fiu":
        raise TypeError(f"node_reals must hold real numbers, got dtype {nr.dtype}")
    if nr.ndim != 1:
        raise ValueError(f"node_reals must be a 1-D array, got shape {nr.shape}")
    n = ni.size // INTS_PER_NODE
    if nr.size != REALS_PER_NODE * n:
        raise ValueError(f"node_reals must hold {REALS_PER_NODE} values per node: {n} nodes need "
                         f"{REALS_PER_NODE * n}, got {nr.size}")
    return ni, to_float32("node_reals", nr, allow_nonfinite=True)


def tree_root(root: Any, node_ints: np.ndarray) -> int:
    """The index of an existing node of a checked ``node_ints`` (see node_arrays)."""
    n = node_ints.size // INTS_PER_NODE
    return index("root", root, n, f"the tree has {n} nodes")
