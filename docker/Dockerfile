# syntax=docker/dockerfile:1
# COBRA-PPM inference service: REST on 8000 (also /metrics, /healthz, /readyz), gRPC on 50051.
#
# Build from the repository root (scripts/build_image.sh does it with podman or Docker,
# with a local Debian base where no registry is reachable):
#   docker build -f docker/Dockerfile -t cobra-ppm:0.1.0 .
#   podman build --format docker -f docker/Dockerfile -t cobra-ppm:0.1.0 .
# Run:
#   docker run --rm --cpus 2 -p 8000:8000 -p 50051:50051 cobra-ppm:0.1.0   (2 CPUs: 2 workers)
#
# Dependencies come from docker/requirements-server.lock (every package pinned with its
# sha256 hashes, torch==2.13.0+cpu among them, so the image carries no CUDA libraries),
# installed in a layer of their own before any source is copied: a code change rebuilds
# only the small layer that installs the project itself.
#
# Build inputs that leave no trace in the image (scripts/build_image.sh passes them; with
# none, pip reaches PyPI and the PyTorch CPU index directly):
#   --secret id=pip-ca,src=CA_BUNDLE     the CA bundle pip trusts (a TLS proxy's, say)
#   --build-context wheels=DIR           a folder of wheels pip may take (the locked torch)
#   --build-arg TORCH_INDEX_URL=URL      torch's index ("" when DIR has the wheel)
#   --build-arg PYTHON_IMAGE=IMAGE       the base (a local Debian one where no registry is)
# The first two are mounted into the dependency install alone (RUN --mount) and the ARG is
# the build stage's: the runtime stage copies the venv only. podman needs
# `--format docker` to keep the HEALTHCHECK (the OCI format has no such field).

ARG PYTHON_IMAGE=python:3.11-slim

# ---------------------------------------------------------------------------
# empty unless `--build-context wheels=DIR` replaces it
FROM scratch AS wheels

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
#    The hashes hold for whatever source a file comes from: the index, the wheels folder.
#    Then, in the same layer, what the server never loads goes (measured: every module
#    file in sys.modules and every mapped .so of the server and its workers after REST
#    and gRPC queries, docs/deploy.md): torch's C++ headers, CMake files, test binaries
#    (torch/bin keeps torch_shm_manager, which `import torch` requires) and test libraries; PyBullet's data, examples and gym environments (the towers are
#    built from primitives); sympy, mpmath and networkx (torch imports them only for
#    torch.compile and symbolic shapes); every `tests` folder; static libraries. The
#    bytecode stays: the root filesystem is read-only, so nothing would recompile it.
COPY docker/requirements-server.lock ./
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
RUN --mount=type=secret,id=pip-ca \
    --mount=type=bind,from=wheels,target=/run/wheels \
    if [ -s /run/secrets/pip-ca ]; then export PIP_CERT=/run/secrets/pip-ca; fi \
    && pip install --no-cache-dir -q --require-hashes --only-binary=:all: \
        --find-links /run/wheels ${TORCH_INDEX_URL:+--extra-index-url "$TORCH_INDEX_URL"} \
        -r requirements-server.lock \
    && site=$(python -c 'import sysconfig; print(sysconfig.get_path("purelib"))') \
    && find "$site"/torch/bin -mindepth 1 ! -name torch_shm_manager -exec rm -rf {} + \
    && rm -rf "$site"/torch/include "$site"/torch/share "$site"/torch/test \
        "$site"/torch/lib/libaoti_custom_ops.so "$site"/torch/lib/libbackend_with_compiler.so \
        "$site"/torch/lib/libjitbackend_test.so "$site"/torch/lib/libtorchbind_test.so \
        "$site"/pybullet_data "$site"/pybullet_envs "$site"/pybullet_examples \
        "$site"/pybullet_robots "$site"/pybullet_utils "$site"/eglRenderer.*.so \
        "$site"/sympy "$site"/mpmath "$site"/networkx "$site"/isympy.py /opt/venv/bin/isympy \
    && find "$site" -depth -type d -name tests -exec rm -rf {} + \
    && find "$site" -name '*.a' -delete

# 2. the project, without dependencies (all installed above) and without build isolation
#    (its build backend, setuptools and wheel, is in the lock too): the client
#    distribution (./client) and the server's, which depends on it by path (setup.py);
#    pip check fails the build if the lock and the two pyproject.toml files disagree.
COPY pyproject.toml setup.py README.md ./
COPY service ./service
COPY client ./client
# Then the installers go too (pip, setuptools, wheel: never imported by the server), and
# the metadata of the packages removed above, once pip check has read it.
# The project itself is pinned by the checkout; its dependencies by the lock above.
# hadolint ignore=DL3013
RUN pip install --no-cache-dir -q --no-deps --no-build-isolation ./client . \
    && pip check \
    && site=$(python -c 'import sysconfig; print(sysconfig.get_path("purelib"))') \
    && rm -rf "$site"/sympy-*.dist-info "$site"/mpmath-*.dist-info "$site"/networkx-*.dist-info \
    && python -m pip uninstall -q -y pip setuptools wheel

# ---------------------------------------------------------------------------
FROM ${PYTHON_IMAGE} AS runtime

LABEL org.opencontainers.image.title="cobra-ppm" \
      org.opencontainers.image.description="Causal Bayesian reasoning for robot block stacking (Pyro + PyBullet), REST and gRPC" \
      org.opencontainers.image.licenses="MIT"

# /app made here: buildah's WORKDIR does not create it, and a read-only root filesystem
# cannot have it made at start (`podman play kube` refuses to start the pod then)
RUN groupadd --system --gid 10001 cobra \
    && useradd --system --uid 10001 --gid cobra --no-create-home \
       --home-dir /nonexistent --shell /usr/sbin/nologin cobra \
    && mkdir -p /app

COPY --from=build /opt/venv /opt/venv
COPY docker/healthcheck.py /opt/cobra-ppm/healthcheck.py

# Configuration is the COBRA_ environment (see the README's config table); flags
# given after the image name win, e.g. `docker run IMAGE --host 0.0.0.0 --workers 4`.
# No COBRA_WORKERS: the server starts one worker per CPU of the container's CPU limit
# (`--cpus 1` -> 1), else per CPU it may run on.
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    COBRA_HOST=0.0.0.0 \
    COBRA_HTTP_PORT=8000 \
    COBRA_GRPC_PORT=50051 \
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
