"""Messages of schema 2 (package ``wmra.v1``): ``from wmra.v1 import wmra_pb2``."""
