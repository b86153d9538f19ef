"""Wire code of package ``cobra_ppm.v1`` (from ``proto/cobra_ppm/v1/cobra_ppm.proto``).

``cobra_ppm_pb2`` / ``cobra_ppm_pb2_grpc`` are generated: do not edit them, regenerate
with ``python scripts/gen_proto.py`` (a test fails when they are stale).
:mod:`cobra_ppm_client.v1.convert` turns the messages into the REST-shaped
dictionaries and back, for the client, the server's gRPC servicer, the bench and
the tests alike. Needs the ``[grpc]`` extra (grpcio, protobuf).
"""
