"""Foxglove's own npm packages for the tests (JSON Schemas, the TypeScript MCAP reader), installed once
into a cache folder; a test that needs them skips when node, npm or the registry is missing."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

PACKAGES = ("@foxglove/schemas@2", "@mcap/core@2", "@mcap/support@1")
"""What the tests load: Foxglove's message schemas, its MCAP reader and the reader's decompressors."""
_INSTALL_TIMEOUT_S = 300


def node_modules() -> Path:
    """The folder holding :data:`PACKAGES` (``$HIL_NPM_DIR`` or a folder under the temp dir).

    Skips the calling test when they cannot be installed.
    """
    if shutil.which("node") is None or shutil.which("npm") is None:
        pytest.skip("node and npm are needed for Foxglove's own schemas and MCAP reader")
    key = hashlib.sha256(" ".join(PACKAGES).encode()).hexdigest()[:12]
    root = Path(os.environ.get("HIL_NPM_DIR") or Path(tempfile.gettempdir()) / f"mullaya-hil-npm-{key}")
    done = root / "node_modules" / ".mullaya-complete"
    if done.exists():
        return root / "node_modules"
    root.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix="npm-", dir=root.parent))
    try:
        (staging / "package.json").write_text(json.dumps({"name": "mullaya-hil-test-deps", "private": True}))
        proc = subprocess.run(["npm", "install", "--no-audit", "--no-fund", "--silent", *PACKAGES], cwd=staging,
                              capture_output=True, text=True, timeout=_INSTALL_TIMEOUT_S)
        if proc.returncode != 0:
            pytest.skip(f"npm install failed: {(proc.stderr or proc.stdout).strip()[-300:]}")
        (staging / "node_modules" / ".mullaya-complete").write_text("ok")
        try:
            staging.rename(root)  # atomic: a concurrent run either sees all of it or none
        except OSError:
            if not done.exists():  # not another run's finished copy: something is wrong with the folder
                raise
    except subprocess.TimeoutExpired:
        pytest.skip("npm install timed out")
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return root / "node_modules"


def run_node(script: Path, *args: str, timeout_s: float = 120.0) -> dict:
    """Run a node script of ours with the packages on its path; its stdout is one JSON document."""
    modules = node_modules()
    env = dict(os.environ, NODE_PATH=str(modules))
    proc = subprocess.run(["node", str(script), *args], capture_output=True, text=True, timeout=timeout_s, env=env)
    assert proc.returncode == 0, f"{script.name} failed: {proc.stderr[-2000:]}"
    return json.loads(proc.stdout)
