"""Generated gRPC stubs of `territory.v1` (by scripts/gen_proto.py; do not edit)."""
