# syntax=docker/dockerfile:1
# COBRA-PPM inference service: REST on 8000 (also /metrics, /healthz, /readyz), gRPC on 50051.
#
# Build from the repository root:
#   docker build -f docker/Dockerfile -t cobra-ppm:0.1.0 .
# Run:
#   docker run --rm -p 8000:8000 -p 50051:50051 -e COBRA_WORKERS=2 cobra-ppm:0.1.0
#
# The install step is the README's: torch==2.13.0 first (the CPU build, so the
# image carries no CUDA libraries), then the package with the [server] extra.
# It is a regular install, not the README's editable one: an image has no checkout.

ARG PYTHON_IMAGE=python:3.11-slim

# ---------------------------------------------------------------------------
FROM ${PYTHON_IMAGE} AS build

ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONDONTWRITEBYTECODE=1
RUN python -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH

ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
RUN pip install --no-cache-dir -q --index-url "${TORCH_INDEX_URL}" torch==2.13.0

WORKDIR /src
COPY pyproject.toml setup.py README.md ./
COPY service ./service
COPY client ./client
# The project itself is pinned by the checkout; its dependencies by pyproject.toml.
# hadolint ignore=DL3013
RUN pip install --no-cache-dir -q '.[server]'

# ---------------------------------------------------------------------------
FROM ${PYTHON_IMAGE} AS runtime

LABEL org.opencontainers.image.title="cobra-ppm" \
      org.opencontainers.image.description="Causal Bayesian reasoning for robot block stacking (Pyro + PyBullet), REST and gRPC" \
      org.opencontainers.image.licenses="MIT"

RUN groupadd --system --gid 10001 cobra \
    && useradd --system --uid 10001 --gid cobra --no-create-home \
       --home-dir /nonexistent --shell /usr/sbin/nologin cobra

COPY --from=build /opt/venv /opt/venv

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

# Ready = workers up and not draining. python, not curl: the slim image has no curl.
HEALTHCHECK --interval=15s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:%s/readyz' % os.environ.get('COBRA_HTTP_PORT', '8000'), timeout=4)"]

# SIGTERM starts the drain (COBRA_DRAIN_TIMEOUT_S); give the container longer than that to stop.
STOPSIGNAL SIGTERM
ENTRYPOINT ["cobra-ppm", "serve"]
CMD ["--host", "0.0.0.0"]
