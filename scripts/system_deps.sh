#!/usr/bin/env bash
# Debian packages the test suite drives for real: ROS 1 (a real roscore, rospy,
# actionlib, tf2, message generation), Chromium (the /ui page in a headless browser),
# Prometheus (promtool checks the live /metrics) and podman with runc (the image built by
# scripts/build_image.sh and run; debootstrap makes its base where no registry is;
# catatonit, the pause process of the pods `podman play kube` makes; runc
# because crun cannot start containers on these machines: docker/podman/containers.conf).
# Idempotent: packages already installed are not fetched again, and `apt-get update`
# runs only when one is missing.
set -euo pipefail
PACKAGES=(
    ros-core python3-rospy python3-actionlib python3-tf2-ros ros-message-generation
    ros-visualization-msgs python3-visualization-msgs ros-geometry-msgs ros-std-msgs
    ros-actionlib-msgs
    catkin python3-catkin-pkg python3-genmsg python3-genpy python3-httpx
    chromium prometheus
    podman runc catatonit debootstrap iptables
)
missing=()
for package in "${PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed" \
        || missing+=("$package")
done
if [ ${#missing[@]} -eq 0 ]; then
    exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
    echo "system_deps: missing ${missing[*]}; run as root to install them" >&2
    exit 0
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -q >/dev/null
apt-get install -y -q --no-install-recommends "${missing[@]}" >/dev/null
