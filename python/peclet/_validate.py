"""Argument checks shared by the public API: convert or refuse, never reinterpret."""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

#: the largest magnitude the compiled core (float32) can hold
F32_MAX = float(np.finfo(np.float32).max)


def finite_float(name: str, value: Any, *, minimum: float | None = None, maximum: float | None = None,
                 strict_minimum: bool = False) -> float:
    """A finite real number within [minimum, maximum] (or (minimum, ...) if strict)."""
    if type(value) is not float and (isinstance(value, (bool, np.bool_)) or
                                     not isinstance(value, (numbers.Real, np.number))):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    v = float(value)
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


def whole_number(name: str, value: Any, *, minimum: int | None = None, maximum: int | None = None) -> int:
    if type(value) is not int and (isinstance(value, (bool, np.bool_)) or
                                   not isinstance(value, (numbers.Integral, np.integer))):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__}")
    v = int(value)
    if minimum is not None and v < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {v}")
    if maximum is not None and v > maximum:
        raise ValueError(f"{name} must be <= {maximum}, got {v}")
    return v


def _as_array(name: str, value: Any, what: str) -> np.ndarray:
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be {what}, got a string")
    try:
        return np.asarray(value)
    except Exception as exc:  # noqa: BLE001 - ragged or unconvertible input is the caller's error
        raise TypeError(f"{name} must be {what} ({exc})") from exc


def _fit_float32(name: str, arr: np.ndarray, allow_nonfinite: bool = False) -> np.ndarray:
    """C-contiguous float32 copy of a real array, refusing values float32 cannot hold
    rather than rounding them to infinity."""
    if arr.dtype.kind == "f" and arr.dtype.itemsize > 4 and arr.size:
        big = np.isfinite(arr) & (np.abs(arr) > F32_MAX)
        if big.any():
            at = tuple(int(i) for i in np.argwhere(big)[0])
            raise ValueError(f"{name} value {arr[at]} at index {at} does not fit in float32 "
                             f"(|value| <= {F32_MAX:.4g} expected)")
    out = np.ascontiguousarray(arr, dtype=np.float32)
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
    _fit_float32(name, arr)
    return tuple(float(x) for x in arr)


def unit_quaternion(name: str, value: Any) -> tuple[float, float, float, float]:
    """A rotation quaternion (x, y, z, w), normalised; a (near) zero one is refused."""
    q = float_vector(name, value, 4)
    n = math.hypot(*q)  # no overflow or underflow in the squares
    if not n > 1e-12:
        raise ValueError(f"{name} (x, y, z, w) must be a non-zero quaternion, got {value!r}")
    # c / n for each c, looped in C
    return tuple(map(n.__rtruediv__, q))  # type: ignore[return-value]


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
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}{hint}")
    if np.dtype(dtype) == np.float32:
        return _fit_float32(name, arr, allow_nonfinite)
    out = np.ascontiguousarray(arr, dtype=dtype)
    if not allow_nonfinite and out.size and not np.isfinite(out).all():
        bad = int(np.flatnonzero((~np.isfinite(out.reshape(out.shape[0], -1))).any(axis=1))[0])
        raise ValueError(f"{name} holds a non-finite value (first at row {bad})")
    return out


def int_array(name: str, value: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    arr = _as_array(name, value, "an integer array")
    if arr.dtype.kind not in "iu":
        raise TypeError(f"{name} must be an integer array, got dtype {arr.dtype}")
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if arr.size and (arr.min() < np.iinfo(np.int32).min or arr.max() > np.iinfo(np.int32).max):
        raise ValueError(f"{name} holds values outside the int32 range")
    return np.ascontiguousarray(arr, dtype=np.int32)
