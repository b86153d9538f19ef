"""Build hook of the server distribution: its dependency on the client distribution.

The client (``cobra-ppm-client``, built from ./client) is not on PyPI, so the server
depends on it by this checkout's absolute path; ``pip install -e '.[server]'`` (or
``pip install .`` in the image) then installs it from here, offline. Everything else
is in pyproject.toml.
"""

from pathlib import Path

from setuptools import setup

CLIENT = Path(__file__).resolve().parent / "client"

setup(install_requires=[f"cobra-ppm-client[grpc] @ {CLIENT.as_uri()}"])
