"""The checked-in wmra/v1/wmra_pb2.py is exactly what proto/wmra/v1/wmra.proto generates."""

import importlib.util
import unittest

from support import REPO, require


def load_generator():
    spec = importlib.util.spec_from_file_location("generate", REPO / "python" / "generate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


class Generated(unittest.TestCase):
    def test_regenerating_gives_the_checked_in_bytes(self):
        require("grpc_tools.protoc", "regenerate-and-diff of wmra_pb2.py",
                "pip install -r tools/requirements.txt")
        gen = load_generator()
        fresh = gen.generate()
        self.assertEqual(
            fresh, gen.CHECKED_IN.read_bytes(),
            f"{gen.CHECKED_IN} is stale: run `python3 python/generate.py` and commit it")

    def test_the_messages_carry_schema_2_fields(self):
        from wmra.v1 import wmra_pb2 as pb

        names = {f.name for f in pb.PlanResult.DESCRIPTOR.fields}
        self.assertLessEqual({"header", "goal_id", "step", "trajectory", "rejected"}, names)
        self.assertIn("epoch", {f.name for f in pb.Header.DESCRIPTOR.fields})


if __name__ == "__main__":
    unittest.main()
