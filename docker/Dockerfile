# syntax=docker/dockerfile:1
# COBRA-PPM inference service: REST on 8000 (also /metrics, /healthz, /readyz), gRPC on 50051.
#
# Build from the repository root:
#   docker build -f docker/Dockerfile -t cobra-ppm:0.1.0 .
# Run:
#   docker run --rm -p 8000:8000 -p 50051:50051 -e COBRA_WORKERS=2 cobra-ppm:0.1.0
#
# Dependencies come from docker/requirements-server.lock (every package pinned with its
# sha256 hashes, torch==2.13.0+cpu among them, so the image carries no CUDA libraries),
# installed in a layer of their own before any source is copied: a code change rebuilds
# only the small layer that installs the project itself.

ARG PYTHON_IMAGE=python:3.11-slim

# ---------------------------------------------------------------------------
FROM ${PYTHON_IMAGE} AS build

ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONDONTWRITEBYTECODE=1
RUN python -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH

WORKDIR /src
# 1. the dependencies, from the lock alone. --require-hashes refuses any file whose hash
#    is not in the lock and any package the lock does not pin (so the lock must be
#    complete); --only-binary keeps sdist builds (with unhashed build requirements) out.
#    torch's +cpu build is on the PyTorch CPU index, everything else on PyPI.
COPY docker/requirements-server.lock ./
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
RUN pip install --no-cache-dir -q --require-hashes --only-binary=:all: \
        --extra-index-url "${TORCH_INDEX_URL}" -r requirements-server.lock

# 2. the project, without dependencies (all installed above) and without build isolation
#    (its build backend, setuptools and wheel, is in the lock too); pip check fails the
#    build if the lock and pyproject.toml disagree.
COPY pyproject.toml README.md ./
COPY service ./service
COPY client ./client
# The project itself is pinned by the checkout; its dependencies by the lock above.
# hadolint ignore=DL3013
RUN pip install --no-cache-dir -q --no-deps --no-build-isolation . \
    && pip check

# ---------------------------------------------------------------------------
FROM ${PYTHON_IMAGE} AS runtime

LABEL org.opencontainers.image.title="cobra-ppm" \
      org.opencontainers.image.description="Causal Bayesian reasoning for robot block stacking (Pyro + PyBullet), REST and gRPC" \
      org.opencontainers.image.licenses="MIT"

RUN groupadd --system --gid 10001 cobra \
    && useradd --system --uid 10001 --gid cobra --no-create-home \
       --home-dir /nonexistent --shell /usr/sbin/nologin cobra

COPY --from=build /opt/venv /opt/venv
COPY docker/healthcheck.py /opt/cobra-ppm/healthcheck.py

# Configuration is the COBRA_ environment (see the README's config table); flags
# given after the image name win, e.g. `docker run IMAGE --host 0.0.0.0 --workers 4`.
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    COBRA_HOST=0.0.0.0 \
    COBRA_HTTP_PORT=8000 \
    COBRA_GRPC_PORT=50051 \
    COBRA_WORKERS=2 \
    COBRA_DRAIN_TIMEOUT_S=30 \
    COBRA_LOG_LEVEL=info

WORKDIR /app
USER 10001:10001

# 8000: REST, /metrics (Prometheus), /healthz, /readyz; 50051: gRPC
EXPOSE 8000 50051

# Ready = workers up and not draining. The script reads the same COBRA_ variables as the
# server: HTTPS (trusting the configured certificate) when COBRA_TLS_CERT is set; /readyz
# needs no API key. python, not curl: the slim image has no curl.
HEALTHCHECK --interval=15s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "/opt/cobra-ppm/healthcheck.py"]

# SIGTERM starts the drain (COBRA_DRAIN_TIMEOUT_S); give the container longer than that to stop.
STOPSIGNAL SIGTERM
ENTRYPOINT ["cobra-ppm", "serve"]
CMD ["--host", "0.0.0.0"]
