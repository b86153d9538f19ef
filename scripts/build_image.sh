#!/usr/bin/env bash
# Build the server image (docker/Dockerfile) with podman or Docker, here or anywhere.
#
#   scripts/build_image.sh [TAG]        # default cobra-ppm:0.1.0
#
# The base: PYTHON_IMAGE when set; else python:3.11-slim when a registry serves it (or it
# is present already); else a Debian 12 base made here once with debootstrap (Debian's
# Python 3.11, `python` included), imported as localhost/cobra-ppm-base:bookworm.
#
# Build inputs that leave no trace in the image (the Dockerfile mounts them into the
# dependency install alone; see its header):
#   PIP_CA           the CA bundle pip trusts, as a build secret (default: pip's `cert`)
#   WHEELS_DIR       a folder of wheels, as the `wheels` build context (default: pip's
#                    `find-links` folder when it holds the locked torch wheel)
#   TORCH_INDEX_URL  torch's index (default: none when WHEELS_DIR has torch, else the
#                    PyTorch CPU index)
# Other settings: ENGINE (podman, else docker), DEBIAN_MIRROR (default: deb.debian.org),
# BUILD_ARGS (more flags for the build). With podman, CONTAINERS_CONF defaults to
# docker/podman/containers.conf (runc, ulimits the host allows) when runc is installed.
# Prints the image's ID on the last line; removes the image the tag named before, if
# no container uses it.
set -euo pipefail
cd "$(dirname "$0")/.."
TAG=${1:-cobra-ppm:0.1.0}
ENGINE=${ENGINE:-$(command -v podman >/dev/null && echo podman || echo docker)}
LOCAL_BASE=localhost/cobra-ppm-base:bookworm
SLIM=docker.io/library/python:3.11-slim
log() { echo "build_image: $*" >&2; }

if [ "$ENGINE" = podman ] && [ -z "${CONTAINERS_CONF:-}" ] && command -v runc >/dev/null; then
    export CONTAINERS_CONF=$PWD/docker/podman/containers.conf
fi

pip_config() {  # the value of pip's `global.NAME`, the environment's PIP_NAME first
    local env_name
    env_name=PIP_$(echo "$1" | tr 'a-z-' 'A-Z_')
    if [ -n "${!env_name:-}" ]; then echo "${!env_name}"; return; fi
    python3 -m pip config list 2>/dev/null | sed -n "s/^global\.$1='\(.*\)'\$/\1/p" | head -n 1
}

has_image() { "$ENGINE" image inspect "$1" >/dev/null 2>&1; }

debian_base() {  # Debian 12's Python 3.11 as an image, from the Debian mirror apt uses
    local mirror=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
    command -v debootstrap >/dev/null || { log "no registry and no debootstrap: apt-get install debootstrap"; exit 1; }
    rootfs=$(mktemp -d /var/tmp/cobra-ppm-base.XXXXXX)
    trap 'rm -rf "$rootfs"' EXIT  # a failed debootstrap leaves nothing either
    log "making $LOCAL_BASE with debootstrap from $mirror"
    debootstrap --variant=minbase \
        --include=python3,python3-venv,python-is-python3,ca-certificates \
        bookworm "$rootfs" "$mirror" >/dev/null
    # what apt left behind and what no one reads in a container
    rm -rf "$rootfs"/var/cache/apt/* "$rootfs"/var/lib/apt/lists/* \
        "$rootfs"/usr/share/doc/* "$rootfs"/usr/share/man/* "$rootfs"/usr/share/info/*
    tar --numeric-owner -C "$rootfs" -c . \
        | "$ENGINE" import --change 'ENV LANG=C.UTF-8' --change 'CMD ["python3"]' - "$LOCAL_BASE" >/dev/null
    rm -rf "$rootfs"
}

base_image() {
    if [ -n "${PYTHON_IMAGE:-}" ]; then echo "$PYTHON_IMAGE"; return; fi
    if has_image "$SLIM" || timeout 120 "$ENGINE" pull -q "$SLIM" >/dev/null 2>&1; then
        echo "$SLIM"; return
    fi
    has_image "$LOCAL_BASE" || debian_base
    echo "$LOCAL_BASE"
}

# the locked torch wheel's file name, from the lock's pin
torch_wheel() {
    local version
    version=$(sed -n 's/^torch==\([^ ]*\) .*/\1/p' docker/requirements-server.lock)
    echo "torch-${version}-cp311-cp311-manylinux_2_28_x86_64.whl"
}

wheels_dir() {
    if [ -n "${WHEELS_DIR:-}" ]; then echo "$WHEELS_DIR"; return; fi
    local folder
    for folder in $(pip_config find-links); do
        folder=${folder#file://}
        if [ -f "$folder/$(torch_wheel)" ]; then echo "$folder"; return; fi
    done
}

BASE=$(base_image)
args=(--build-arg "PYTHON_IMAGE=$BASE" -f docker/Dockerfile -t "$TAG")
CA=${PIP_CA:-$(pip_config cert)}
if [ -n "$CA" ]; then args+=(--secret "id=pip-ca,src=$CA"); fi
WHEELS=$(wheels_dir)
if [ -n "$WHEELS" ]; then args+=(--build-context "wheels=$WHEELS"); fi
if [ -n "${TORCH_INDEX_URL+set}" ]; then
    args+=(--build-arg "TORCH_INDEX_URL=$TORCH_INDEX_URL")
elif [ -n "$WHEELS" ] && [ -f "$WHEELS/$(torch_wheel)" ]; then
    args+=(--build-arg "TORCH_INDEX_URL=")
fi
if [ "$ENGINE" = podman ]; then args+=(--format docker); fi  # OCI has no HEALTHCHECK
# shellcheck disable=SC2206
args+=(${BUILD_ARGS:-})
log "$ENGINE build on $BASE${CA:+, CA $CA}${WHEELS:+, wheels from $WHEELS}"
previous=$("$ENGINE" images -q --no-trunc "$TAG" 2>/dev/null | head -n 1 || true)
iidfile=$(mktemp)
"$ENGINE" build --iidfile "$iidfile" "${args[@]}" . >&2
built=$(cat "$iidfile")
rm -f "$iidfile"
# the image this tag named before, untagged now: its venv layer alone is 0.8 GB, so one
# would pile up per code change (the build stage's layers stay: they are the cache)
if [ -n "$previous" ] && [ "${built#sha256:}" != "${previous#sha256:}" ]; then
    "$ENGINE" rmi "$previous" >/dev/null 2>&1 || true
fi
echo "$built"
