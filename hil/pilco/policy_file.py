"""Policy file (versioned, SHA-256 hashed JSON) and its numpy evaluator for the control loop.

Imports only numpy, json and hashlib (and the dependency-free error module): the control loop can
load and run a trained policy without JAX. Floats are written with Python's shortest round-trip
repr, so a saved policy evaluates bit-for-bit like the exported arrays.

File layout::

    {"format": "mullaya-pilco-policy", "version": 1, "kind": "rbf" | "linear",
     "state_dim": D, "action_dim": F, "angle_indices": [...], "policy_inputs": [...],
     "u_max": [F floats], "arrays": {...}, "metadata": {...}, "sha256": "<hex of the rest>"}

plus ``"squash": "sat"`` for a gSat policy or ``"sin_clip"`` for a sine that holds its peak beyond
+-pi/2; without the key the squash is the sine (so sine policies are written exactly as before).
``"input_bounds": [Dp floats]`` bounds the policy's inputs (:func:`bound_inputs`; 0: that input as it
is), in files of version 2 only; without the key (version 1) no input is bounded.

Arrays: rbf: centres (N, Dp), beta (N, F), lengthscales (F, Dp); linear: weights (F, Dp), bias (F,).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hil.pilco.errors import (
    ConfigError,
    PolicyFileFormatError,
    PolicyFileHashError,
    PolicyFileVersionError,
)

FORMAT = "mullaya-pilco-policy"
VERSION = 1
#: Files of a policy with bounded inputs are version 2: a version-1 reader would ignore the bounds
#: and fly another policy, so it must refuse them instead. Both versions are read.
BOUNDED_VERSION = 2
_REQUIRED = (
    "format",
    "version",
    "kind",
    "state_dim",
    "action_dim",
    "angle_indices",
    "policy_inputs",
    "u_max",
    "arrays",
    "metadata",
    "sha256",
)
_ARRAYS = {"rbf": ("centres", "beta", "lengthscales"), "linear": ("weights", "bias")}


def _sat(u0: np.ndarray) -> np.ndarray:
    return (9.0 * np.sin(u0) + np.sin(3.0 * u0)) / 8.0


def _sin_clip(u0: np.ndarray) -> np.ndarray:
    return np.sin(np.clip(u0, -np.pi / 2, np.pi / 2))


#: Unit saturations of the unsquashed output (the moment-matched twins are in hil.pilco.policy).
SQUASHES: dict[str, Callable[[np.ndarray], np.ndarray]] = {"sin": np.sin, "sat": _sat, "sin_clip": _sin_clip}


def input_bounds_of(bounds: Any) -> tuple[float, ...]:
    """Bounds as the policy applies them: floats, and none at all when every one is 0."""
    out = tuple(float(b) for b in bounds)
    return out if any(b > 0.0 for b in out) else ()


def bound_inputs(p: np.ndarray, bounds: tuple[float, ...]) -> np.ndarray:
    """Policy inputs p (..., Dp) with each entry j of ``bounds[j] > 0`` replaced by
    ``b_j sin(clip(p_j / b_j, -pi/2, pi/2))``: the input itself near 0, at most b_j in size
    (the moment-matched twin is :func:`hil.pilco.moments.bounded_moments`)."""
    b = np.asarray(bounds, float)
    if not b.size or not np.any(b > 0.0):
        return p
    on = b > 0.0
    safe = np.where(on, b, 1.0)
    return np.where(on, safe * np.sin(np.clip(p / safe, -np.pi / 2, np.pi / 2)), p)


def augment(x: np.ndarray, angle_indices: tuple[int, ...] | list[int]) -> np.ndarray:
    """``z = [x, sin x_a, cos x_a]`` for states x (..., D); ``z = x`` without angles."""
    x = np.asarray(x, dtype=np.float64)
    if len(angle_indices) == 0:
        return x
    a = x[..., list(angle_indices)]
    return np.concatenate([x, np.sin(a), np.cos(a)], axis=-1)


@dataclass(frozen=True)
class NumpyPolicy:
    """A trained policy as plain arrays; ``policy(state) -> action`` within ``[-u_max, u_max]``."""

    kind: str
    state_dim: int
    action_dim: int
    angle_indices: tuple[int, ...]
    policy_inputs: tuple[int, ...]
    u_max: np.ndarray
    arrays: dict[str, np.ndarray]
    metadata: dict[str, Any] = field(default_factory=dict)
    squash: str = "sin"
    input_bounds: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        _validate(self)
        object.__setattr__(self, "input_bounds", input_bounds_of(self.input_bounds))

    def unsquashed(self, state: np.ndarray) -> np.ndarray:
        """Policy output before the sine squash, (F,) for a state (D,) or (N, F) for (N, D)."""
        x = np.asarray(state, dtype=np.float64)
        if x.shape[-1] != self.state_dim or x.ndim > 2:
            raise ConfigError(f"policy expects states of dimension {self.state_dim}, got shape {x.shape}")
        p = bound_inputs(augment(x, self.angle_indices)[..., list(self.policy_inputs)], self.input_bounds)
        if self.kind == "linear":
            return p @ self.arrays["weights"].T + self.arrays["bias"]
        c, beta, ls = self.arrays["centres"], self.arrays["beta"], self.arrays["lengthscales"]
        p2 = np.atleast_2d(p)
        out = np.empty((p2.shape[0], self.action_dim))
        for f in range(self.action_dim):  # F is small; each output is one (M, N) BLAS distance matrix
            a, b = p2 / ls[f], c / ls[f]
            d2 = np.sum(a * a, 1)[:, None] + np.sum(b * b, 1)[None, :] - 2.0 * a @ b.T
            out[:, f] = np.exp(-0.5 * np.maximum(d2, 0.0)) @ beta[:, f]
        return out if p.ndim == 2 else out[0]

    def __call__(self, state: np.ndarray) -> np.ndarray:
        """Action ``u_max * squash(pi(z))`` (F,) for a state (D,) (also vectorised over (N, D)).

        Raises:
            ConfigError: the state has the wrong dimension or is not finite.
        """
        if not np.all(np.isfinite(state)):
            raise ConfigError("policy input state is not finite")
        return self.u_max * SQUASHES[self.squash](self.unsquashed(state))

    def to_dict(self) -> dict[str, Any]:
        """The JSON document (with its hash)."""
        body = {
            "format": FORMAT,
            "version": BOUNDED_VERSION if self.input_bounds else VERSION,
            "kind": self.kind,
            "state_dim": self.state_dim,
            "action_dim": self.action_dim,
            "angle_indices": list(self.angle_indices),
            "policy_inputs": list(self.policy_inputs),
            "u_max": self.u_max.tolist(),
            "arrays": {k: v.tolist() for k, v in self.arrays.items()},
            "metadata": self.metadata,
        }
        if self.squash != "sin":
            body["squash"] = self.squash
        if self.input_bounds:
            body["input_bounds"] = list(self.input_bounds)
        body["sha256"] = content_hash(body)
        return body


def content_hash(doc: dict[str, Any]) -> str:
    """SHA-256 of the canonical JSON (sorted keys, compact) of ``doc`` without its ``sha256`` key."""
    body = {k: v for k, v in doc.items() if k != "sha256"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _validate(p: NumpyPolicy) -> None:
    if p.squash not in SQUASHES:
        raise PolicyFileFormatError(f"unknown squash {p.squash!r} (expected one of {sorted(SQUASHES)})")
    if p.kind not in _ARRAYS:
        raise PolicyFileFormatError(f"unknown policy kind {p.kind!r} (expected one of {sorted(_ARRAYS)})")
    missing = [k for k in _ARRAYS[p.kind] if k not in p.arrays]
    if missing:
        raise PolicyFileFormatError(f"{p.kind} policy lacks arrays {missing}")
    d, f, dz = p.state_dim, p.action_dim, p.state_dim + 2 * len(p.angle_indices)
    if any(not 0 <= a < d for a in p.angle_indices) or any(not 0 <= i < dz for i in p.policy_inputs):
        raise PolicyFileFormatError(f"angle_indices/policy_inputs out of range for state_dim {d}")
    dp = len(p.policy_inputs)
    b = np.asarray(p.input_bounds, float)
    if b.size and (b.shape != (dp,) or not np.all(np.isfinite(b)) or np.any(b < 0.0)):
        raise PolicyFileFormatError(f"input_bounds must be {dp} finite numbers >= 0, got {list(p.input_bounds)}")
    arr = p.arrays
    if p.kind == "rbf":
        n = arr["centres"].shape[0] if arr["centres"].ndim == 2 else -1
        want = {"centres": (n, dp), "beta": (n, f), "lengthscales": (f, dp)}
    else:
        want = {"weights": (f, dp), "bias": (f,)}
    want["u_max"] = (f,)
    for name, shape in want.items():
        a = p.u_max if name == "u_max" else arr[name]
        if a.shape != shape:
            raise PolicyFileFormatError(f"array {name!r} has shape {a.shape}, expected {shape}")
        if not np.all(np.isfinite(a)):
            raise PolicyFileFormatError(f"array {name!r} holds NaN or inf")
    if p.kind == "rbf" and np.any(arr["lengthscales"] <= 0):
        raise PolicyFileFormatError("lengthscales must be positive")
    if np.any(p.u_max <= 0):
        raise PolicyFileFormatError("u_max must be positive")


def policy_from_dict(doc: Any) -> NumpyPolicy:
    """Check format, version, keys, hash and shapes of a parsed document; build the policy.

    Raises:
        PolicyFileVersionError, PolicyFileFormatError, PolicyFileHashError.
    """
    if not isinstance(doc, dict):
        raise PolicyFileFormatError("policy file must hold a JSON object")
    if doc.get("format") != FORMAT:
        raise PolicyFileVersionError(f"not a policy file: format {doc.get('format')!r}, expected {FORMAT!r}")
    if doc.get("version") not in (VERSION, BOUNDED_VERSION):
        raise PolicyFileVersionError(
            f"policy file version {doc.get('version')!r} is not supported (this reader: {VERSION}, {BOUNDED_VERSION})"
        )
    if ("input_bounds" in doc) != (doc["version"] == BOUNDED_VERSION):
        raise PolicyFileFormatError(f"policy file version {doc['version']} "
                                    f"{'lacks' if 'input_bounds' not in doc else 'may not hold'} input_bounds")
    missing = [k for k in _REQUIRED if k not in doc]
    if missing:
        raise PolicyFileFormatError(f"policy file lacks keys {missing}")
    try:
        actual = content_hash(doc)
    except (TypeError, ValueError) as exc:
        raise PolicyFileFormatError(f"policy file content cannot be hashed: {exc}") from exc
    if actual != doc["sha256"]:
        raise PolicyFileHashError(f"policy file hash mismatch: recorded {doc['sha256']!r}, content {actual!r}")
    try:
        arrays = {k: np.asarray(v, dtype=np.float64) for k, v in dict(doc["arrays"]).items()}
        return NumpyPolicy(
            kind=str(doc["kind"]),
            state_dim=int(doc["state_dim"]),
            action_dim=int(doc["action_dim"]),
            angle_indices=tuple(int(a) for a in doc["angle_indices"]),
            policy_inputs=tuple(int(i) for i in doc["policy_inputs"]),
            u_max=np.asarray(doc["u_max"], dtype=np.float64),
            arrays=arrays,
            metadata=dict(doc["metadata"]),
            squash=str(doc.get("squash", "sin")),
            input_bounds=tuple(float(b) for b in doc.get("input_bounds", ())),
        )
    except (TypeError, ValueError) as exc:
        if isinstance(exc, PolicyFileFormatError):
            raise
        raise PolicyFileFormatError(f"policy file has a malformed field: {exc}") from exc


def save_policy(path: str | Path, policy: NumpyPolicy) -> str:
    """Write ``policy`` as JSON (atomically: temp file then rename); return its SHA-256."""
    doc = policy.to_dict()
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, sort_keys=True, indent=1, allow_nan=False), encoding="utf-8")
    tmp.replace(path)
    return str(doc["sha256"])


def load_policy(path: str | Path) -> NumpyPolicy:
    """Read and verify a policy file.

    Raises:
        PolicyFileFormatError: unreadable, not JSON, missing keys, wrong shapes.
        PolicyFileVersionError: other format or version.
        PolicyFileHashError: content does not match its hash.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
        doc = json.loads(text)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PolicyFileFormatError(f"cannot read policy file {str(path)!r}: {exc}") from exc
    return policy_from_dict(doc)
