"""Checks of what comes from outside (service / action requests, command-line arguments), made
before anything is used: one home for the rules, each raising :class:`DataError` with one line
that names the field and what it must be.

- :func:`check_request_numbers`: every floating-point field of a request, nested messages and
  arrays included, is finite (a NaN or infinity is never a meaningful robot or model setting).
- :func:`check_seed`, :func:`check_count`, :func:`check_number`: one numeric field in its range.
- :func:`check_name`: a name that becomes a file or folder name (a demonstration id, a bag name):
  letters, digits, ``_ . -``, not starting with a dot, no separators, no ``..``.
- :func:`check_path`: a path given by a caller: no ``..`` component, no NUL byte, its last
  component a safe name when it names something lfd creates.
- :func:`new_recording_token`, :func:`token_digest`, :func:`check_recording_owner`: who may act on
  the robot while a demonstration is recorded. ``/lfd/start_recording`` answers its caller with a
  random token; the recorder's latched status topic carries only the token's SHA-256; a request
  that moves the robot during a recording (``/lfd/run_teacher``) must carry the token, so a second
  client cannot act under someone else's recording (a ROS 2 service request does not say who calls).
  :func:`recording_owner_topic`: where the owner shows it is still there.
"""
from __future__ import annotations

import hashlib
import math
import os
import pathlib
import re
import secrets
from typing import Any

from lfd_data.model import DataError

SEED_MAX = 2**63 - 1            # seeds travel as int64 / uint64 in lfd_msgs
MAX_CHAINS = 1000               # MCMC budget a request may ask for (the thesis: 10 chains x 1000 sweeps)
MAX_ITERATIONS = 1_000_000
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.\-]{0,127}")


def check_seed(value: Any, what: str = "seed", default_marker: int | None = -1) -> int:
    """An integer seed in [0, 2**63 - 1] (``default_marker``, e.g. -1 = "the node's parameter", passes)."""
    try:
        seed = int(value)
    except (TypeError, ValueError):
        raise DataError(f"{what} must be an integer (got {value!r})") from None
    if default_marker is not None and seed == default_marker:
        return seed
    if not 0 <= seed <= SEED_MAX:
        extra = f" or {default_marker} for the default" if default_marker is not None else ""
        raise DataError(f"{what} must lie in 0 .. {SEED_MAX}{extra} (got {seed})")
    return seed


def check_mcmc_budget(request: Any) -> None:
    """``chains`` / ``iterations`` (0 = the node's parameter) and ``seed`` (-1 = the node's) of a
    segmentation or learning request."""
    check_count(request.chains, "chains", 1, MAX_CHAINS, default_zero=True)
    check_count(request.iterations, "iterations", 1, MAX_ITERATIONS, default_zero=True)
    check_seed(request.seed, "seed")


def check_count(value: Any, what: str, minimum: int = 1, maximum: int = 10**6, default_zero: bool = False) -> int:
    """An integer in [minimum, maximum] (0 passes with ``default_zero``: "use the default")."""
    try:
        n = int(value)
    except (TypeError, ValueError):
        raise DataError(f"{what} must be an integer (got {value!r})") from None
    if default_zero and n == 0:
        return 0
    if not minimum <= n <= maximum:
        extra = " (0 = the default)" if default_zero else ""
        raise DataError(f"{what} must lie in {minimum} .. {maximum}{extra} (got {n})")
    return n


def check_number(value: Any, what: str, minimum: float | None = None, maximum: float | None = None,
                 strict_minimum: bool = False) -> float:
    """A finite float within the given bounds."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise DataError(f"{what} must be a number (got {value!r})") from None
    if not math.isfinite(x):
        raise DataError(f"{what} must be a finite number (got {'NaN' if math.isnan(x) else x})")
    if minimum is not None and (x <= minimum if strict_minimum else x < minimum):
        raise DataError(f"{what} must be {'>' if strict_minimum else '>='} {minimum:g} (got {x:g})")
    if maximum is not None and x > maximum:
        raise DataError(f"{what} must be <= {maximum:g} (got {x:g})")
    return x


def check_name(value: Any, what: str = "name") -> str:
    """A name that becomes one file or folder name: ``[A-Za-z0-9][A-Za-z0-9_.-]*``, <= 128
    characters, no ``..`` (so never a separator, never outside the folder it is put in)."""
    name = str(value)
    if not NAME_PATTERN.fullmatch(name) or ".." in name:
        raise DataError(f"{what} {name!r} is not a safe name (letters, digits, '_', '.', '-'; no '/', no '..', "
                        f"not starting with '.'; at most 128 characters)")
    return name


def check_path(value: Any, what: str = "path", name_last: bool = False) -> pathlib.Path:
    """A caller's path: not empty, no NUL byte, no ``..`` component (``name_last``: its last
    component is a :func:`check_name` name, for something lfd creates)."""
    text = os.fspath(value) if isinstance(value, os.PathLike) else str(value)
    if not text.strip():
        raise DataError(f"{what} is empty")
    if "\x00" in text:
        raise DataError(f"{what} {text!r} contains a NUL byte")
    p = pathlib.PurePath(text)
    if ".." in p.parts:
        raise DataError(f"{what} {text!r} must not contain '..'")
    if name_last:
        check_name(p.name, f"the last part of {what}")
    return pathlib.Path(text)


def _field_values(msg: Any, prefix: str):
    fields = getattr(msg, "get_fields_and_field_types", None)
    if fields is None:
        return
    for name, ftype in fields().items():
        value = getattr(msg, name)
        where = f"{prefix}{name}"
        base = ftype.split("<", 1)[-1].rstrip(">").split(",")[0] if ftype.startswith("sequence<") else ftype.split("[")[0]
        if base in ("double", "float", "float64", "float32"):
            yield where, value      # a number, or a sequence / array of them
        elif "/" in base:   # a nested message, or a sequence / array of them
            if ftype == base:
                yield from _field_values(value, where + ".")
            else:
                for i, v in enumerate(value):
                    label = f" ({v.demo_id!r})" if getattr(v, "demo_id", "") else ""   # name the demonstration
                    yield from _field_values(v, f"{where}[{i}]{label}.")


def check_request_numbers(request: Any, what: str = "request") -> Any:
    """Every floating-point field of ``request`` (nested messages and arrays included) is finite."""
    import numpy as np

    for where, value in _field_values(request, ""):
        a = np.asarray(value, dtype=float).reshape(-1)
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            at = f"{where}[{bad[0]}]" if np.ndim(value) else where
            x = a[bad[0]]
            raise DataError(f"{what} field {at} must be a finite number (got {'NaN' if np.isnan(x) else x})")
    return request


def new_recording_token() -> str:
    """A fresh, unguessable recording token (32 hex digits)."""
    return secrets.token_hex(16)


def token_digest(token: str) -> str:
    """SHA-256 (hex) of a recording token: what the recorder publishes instead of the token."""
    return hashlib.sha256(str(token).encode("utf-8")).hexdigest()


def recording_owner_topic(token_sha256: str) -> str:
    """The topic whose publisher stands for a recording's owner in the graph (the recorder's
    owner watch, ``lfd_sim_bridge.recorder_node``): ``/lfd/recorder/owner_<first 16 hex digits of
    the token's SHA-256>``. The owner holds a publisher on it while it records; a recording whose
    owner had one and has none any more (its process died) is closed by the recorder."""
    digest = str(token_sha256)
    if not re.fullmatch(r"[0-9a-f]{16,64}", digest):
        raise DataError(f"recording_owner_topic: not a token digest: {digest!r}")
    return f"/lfd/recorder/owner_{digest[:16]}"


def check_recording_owner(status: dict, token: str, action: str) -> None:
    """Refuse ``action`` (e.g. "teacher run") while the recorder (its ``status``: the JSON of
    ``/lfd/recorder/status``) records for another caller: ``token`` must be the one its
    ``/lfd/start_recording`` returned. Idle recorder: anything passes."""
    if not status or status.get("state") != "recording":
        return
    digest = status.get("token_sha256")
    if digest and token and secrets.compare_digest(token_digest(token), str(digest)):
        return
    why = ("the request carries no recording_token" if not token
           else "the request's recording_token is not this recording's")
    raise DataError(f"{action} refused: the recorder is recording {status.get('demo_id')!r} for another caller ({why}); "
                    f"pass the token /lfd/start_recording returned, or wait for its /lfd/stop_recording")
