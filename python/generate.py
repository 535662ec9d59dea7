"""Generate wmra/v1/wmra_pb2.py from proto/wmra/v1/wmra.proto, or check that the checked-in
file is what generation gives (``--check``, exit 1 with a diff summary when not).

Needs grpcio-tools at the version pinned in tools/requirements.txt (the generated code depends
on its protoc): ``pip install -r tools/requirements.txt``. Run from anywhere:

    python3 python/generate.py          # rewrite the checked-in file
    python3 python/generate.py --check  # what the tests run
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
PROTO_ROOT = HERE.parent / "proto"
PROTO = PROTO_ROOT / "wmra" / "v1" / "wmra.proto"
CHECKED_IN = HERE / "wmra" / "v1" / "wmra_pb2.py"


def generate() -> bytes:
    """The bytes protoc (grpc_tools) writes for wmra.proto."""
    from grpc_tools import protoc

    with tempfile.TemporaryDirectory() as out:
        rc = protoc.main(["protoc", f"-I{PROTO_ROOT}", f"--python_out={out}", str(PROTO)])
        if rc != 0:
            raise RuntimeError(f"protoc failed with status {rc} on {PROTO}")
        return (Path(out) / "wmra" / "v1" / "wmra_pb2.py").read_bytes()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="compare, do not write")
    args = p.parse_args()
    fresh = generate()
    if not args.check:
        CHECKED_IN.write_bytes(fresh)
        print(f"wrote {CHECKED_IN} ({len(fresh)} bytes)")
        return 0
    old = CHECKED_IN.read_bytes() if CHECKED_IN.exists() else b""
    if old == fresh:
        print(f"{CHECKED_IN.name} is up to date ({len(fresh)} bytes)")
        return 0
    print(f"{CHECKED_IN} differs from what {PROTO} generates ({len(old)} vs {len(fresh)} "
          "bytes): run `python3 python/generate.py` and commit it", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
