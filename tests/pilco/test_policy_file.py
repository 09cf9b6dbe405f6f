"""Policy file: round trip, jax-free import, and specific errors for broken files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hil.pilco.errors import (
    ConfigError,
    PolicyFileFormatError,
    PolicyFileHashError,
    PolicyFileVersionError,
)
from hil.pilco.policy_file import NumpyPolicy, content_hash, load_policy, save_policy


def _rbf_policy() -> NumpyPolicy:
    rng = np.random.default_rng(40)
    arrays = {
        "centres": rng.standard_normal((5, 3)),
        "beta": rng.standard_normal((5, 2)),
        "lengthscales": np.exp(rng.standard_normal((2, 3)) * 0.3),
    }
    return NumpyPolicy("rbf", 2, 2, (1,), (0, 2, 3), np.array([2.0, 0.5]), arrays, {"dt": 0.2, "note": "test"})


def _write(path: Path, doc: dict) -> None:
    path.write_text(json.dumps(doc))


def test_round_trip_is_exact(tmp_path: Path) -> None:
    pol = _rbf_policy()
    digest = save_policy(tmp_path / "p.json", pol)
    back = load_policy(tmp_path / "p.json")
    assert digest == content_hash(back.to_dict()) and back.metadata == pol.metadata
    x = np.random.default_rng(41).standard_normal((20, 2))
    np.testing.assert_array_equal(back(x), pol(x))
    assert np.all(np.abs(back(x)) <= pol.u_max)
    assert back(x[0]).shape == (2,)


def test_linear_round_trip(tmp_path: Path) -> None:
    pol = NumpyPolicy(
        "linear",
        3,
        1,
        (),
        (0, 1, 2),
        np.array([1.0]),
        {"weights": np.array([[0.5, -1.0, 2.0]]), "bias": np.array([0.1])},
    )
    save_policy(tmp_path / "lin.json", pol)
    x = np.array([0.1, 0.2, 0.3])
    assert load_policy(tmp_path / "lin.json")(x) == pytest.approx(np.sin(0.05 - 0.2 + 0.6 + 0.1))


def test_sat_squash_round_trip_and_sine_files_unchanged(tmp_path: Path) -> None:
    sine = _rbf_policy()
    sat = NumpyPolicy(**{**sine.__dict__, "squash": "sat"})
    assert "squash" not in sine.to_dict()  # sine policies keep the original layout and hash
    save_policy(tmp_path / "s.json", sat)
    back = load_policy(tmp_path / "s.json")
    x = np.array([0.3, 2.9])
    u0 = sine.unsquashed(x)
    assert back.squash == "sat"
    np.testing.assert_array_equal(back(x), sat(x))
    np.testing.assert_allclose(back(x), sine.u_max * (9 * np.sin(u0) + np.sin(3 * u0)) / 8, rtol=1e-12)
    assert not np.allclose(back(x), sine(x))
    with pytest.raises(PolicyFileFormatError, match="unknown squash"):
        NumpyPolicy(**{**sine.__dict__, "squash": "tanh"})


def test_clipped_sine_holds_full_action_beyond_the_peak(tmp_path: Path) -> None:
    """Past +-pi/2 the sine turns back (a larger error would get less action, then the opposite one);
    the clipped sine holds the full action there and is the sine inside."""
    lin = NumpyPolicy("linear", 1, 1, (), (0,), np.array([2.0]), {"weights": np.array([[1.0]]), "bias": np.array([0.0])})
    clip = NumpyPolicy(**{**lin.__dict__, "squash": "sin_clip"})
    save_policy(tmp_path / "c.json", clip)
    back = load_policy(tmp_path / "c.json")
    assert back.squash == "sin_clip"
    x = np.array([[-4.0], [-2.0], [-0.7], [0.0], [1.2], [np.pi / 2], [2.5], [4.0]])
    u = back(x)[:, 0]
    np.testing.assert_array_equal(u[[0, 1]], -2.0)
    np.testing.assert_array_equal(u[[5, 6, 7]], 2.0)
    np.testing.assert_allclose(u[[2, 3, 4]], 2.0 * np.sin(x[[2, 3, 4], 0]), rtol=1e-15)
    assert np.all(np.diff(u) >= 0), "monotonic in the pre-squash output"
    assert lin(np.array([4.0]))[0] < 0 < u[-1], "the plain sine flips sign at 4 rad; the clipped one does not"


def test_importing_the_evaluator_does_not_import_jax(tmp_path: Path) -> None:
    save_policy(tmp_path / "p.json", _rbf_policy())
    code = (
        "import sys\n"
        "from hil.pilco.policy_file import load_policy\n"
        f"p = load_policy({str(tmp_path / 'p.json')!r})\n"
        "p([0.1, 0.2])\n"
        "assert 'jax' not in sys.modules, sorted(m for m in sys.modules if m.startswith('jax'))\n"
        "import hil.pilco\n"
        "assert 'jax' not in sys.modules\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_corrupted_content_is_a_hash_error(tmp_path: Path) -> None:
    doc = _rbf_policy().to_dict()
    doc["arrays"]["beta"][0][0] += 1e-9  # one flipped digit
    _write(tmp_path / "p.json", doc)
    with pytest.raises(PolicyFileHashError, match="hash mismatch"):
        load_policy(tmp_path / "p.json")


def test_wrong_version_and_format(tmp_path: Path) -> None:
    doc = _rbf_policy().to_dict()
    doc["version"] = 3
    _write(tmp_path / "v.json", doc)
    with pytest.raises(PolicyFileVersionError, match="version 3"):
        load_policy(tmp_path / "v.json")
    _write(tmp_path / "f.json", {"format": "something-else"})
    with pytest.raises(PolicyFileVersionError, match="not a policy file"):
        load_policy(tmp_path / "f.json")


def test_missing_key(tmp_path: Path) -> None:
    doc = _rbf_policy().to_dict()
    del doc["u_max"]
    doc["sha256"] = content_hash(doc)
    _write(tmp_path / "p.json", doc)
    with pytest.raises(PolicyFileFormatError, match="lacks keys.*u_max"):
        load_policy(tmp_path / "p.json")
    doc = _rbf_policy().to_dict()
    del doc["arrays"]["beta"]
    doc["sha256"] = content_hash(doc)
    _write(tmp_path / "a.json", doc)
    with pytest.raises(PolicyFileFormatError, match="lacks arrays.*beta"):
        load_policy(tmp_path / "a.json")


def test_wrong_shape(tmp_path: Path) -> None:
    doc = _rbf_policy().to_dict()
    doc["arrays"]["lengthscales"] = [[1.0, 1.0], [1.0, 1.0]]  # (2, 2) instead of (2, 3)
    doc["sha256"] = content_hash(doc)
    _write(tmp_path / "p.json", doc)
    with pytest.raises(PolicyFileFormatError, match="lengthscales.*shape"):
        load_policy(tmp_path / "p.json")


def test_not_json_and_truncated(tmp_path: Path) -> None:
    save_policy(tmp_path / "p.json", _rbf_policy())
    text = (tmp_path / "p.json").read_text()
    (tmp_path / "t.json").write_text(text[: len(text) // 2])
    with pytest.raises(PolicyFileFormatError, match="cannot read"):
        load_policy(tmp_path / "t.json")
    with pytest.raises(PolicyFileFormatError, match="cannot read"):
        load_policy(tmp_path / "missing.json")


def test_bad_state_at_call_time() -> None:
    pol = _rbf_policy()
    with pytest.raises(ConfigError, match="dimension 2"):
        pol(np.zeros(3))
    with pytest.raises(ConfigError, match="not finite"):
        pol(np.array([np.nan, 0.0]))
