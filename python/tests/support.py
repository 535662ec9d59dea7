"""What the Python tests share: the skip policy of the repository's Python checks and the way
to the Rust `wmra` binary.

A missing tool fails the test with an install hint; only WMRA_SKIP_PYTHON_CHECKS=1 skips it,
saying loudly on stderr what was skipped (the policy of crates/model/tests/common/python.rs).
"""

import importlib
import os
import shutil
import sys
import unittest
from pathlib import Path

SKIP_VAR = "WMRA_SKIP_PYTHON_CHECKS"
REPO = Path(__file__).resolve().parents[2]


def missing(what: str, why: str, hint: str):
    """Fail (or, with WMRA_SKIP_PYTHON_CHECKS=1, skip loudly) for a missing tool."""
    if os.environ.get(SKIP_VAR) == "1":
        print(f"\n==================== SKIPPED: {what} ====================\n{why}.\n"
              f"Skipped because {SKIP_VAR}=1; `{hint}` and unset {SKIP_VAR} to run it.\n",
              file=sys.stderr, flush=True)
        raise unittest.SkipTest(why)
    raise AssertionError(f"{what}: {why}. Install with `{hint}` (from the repository root), "
                         f"or set {SKIP_VAR}=1 to skip this check.")


def require(module: str, what: str, hint: str):
    """Import ``module`` for check ``what``, or fail / skip as :func:`missing` says."""
    try:
        return importlib.import_module(module)
    except ImportError as e:
        missing(what, f"python3 cannot import {module}: {e}", hint)


def wmra_bin(what: str) -> str:
    """The `wmra` binary: $WMRA_BIN (the Rust test sets it), else the cargo build in
    $CARGO_TARGET_DIR or target/ (or ~/.cache/wmra-target, .ci/run's default), else `wmra` on
    PATH."""
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    # .ci/run's default build directory when none is set.
    cache = Path.home() / ".cache" / "wmra-target"
    for c in (os.environ.get("WMRA_BIN"), target / "debug" / "wmra", cache / "debug" / "wmra",
              shutil.which("wmra")):
        if c and Path(c).is_file():
            return str(c)
    missing(what, "no wmra binary (WMRA_BIN unset, none in the cargo target dir or on PATH)",
            "cargo build -p wmra")
