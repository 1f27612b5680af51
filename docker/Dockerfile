# syntax=docker/dockerfile:1
#
# The maglev ROS 2 workspace on the official ROS 2 Jazzy image (Ubuntu 24.04 noble).
#
# The build context is the REPOSITORY ROOT, not docker/:
#
#     docker build -f docker/Dockerfile -t maglev-ros:jazzy .        # from the repo root
#     docker compose -f docker/compose.yaml build                    # same image, see compose.yaml
#     docker build -f docker/Dockerfile --build-arg ROS_TAG=jazzy-ros-base-noble .
#
# Needs BuildKit (Docker's default builder since 23.0; compose v2 uses it): for COPY --chmod
# and for the context filter docker/Dockerfile.dockerignore (BuildKit reads
# <Dockerfile>.dockerignore next to the Dockerfile in place of a .dockerignore at the context
# root), which sends only src/, config/ and the two files of docker/ copied below instead of
# the whole repository (.venv alone is ~600 MB).
#
# What the image holds: /ws/src (the seven ament_python packages; ros2_ws/src in the repo is a
# symlink to ../src, so the real directory is copied), /ws/config (vehicle, scenarios, ROS params
# files; src/maglev_bringup/config -> ../../config resolves to it), /ws/install (colcon build).
# Dependencies: apt packages via rosdep from the package.xml files, plus the few Python
# packages noble lacks (docker/requirements-pip.txt) via pip.
#
# ROS_TAG: a tag of the official `ros` image for Jazzy that has rosdep and colcon (the default
# `jazzy` = jazzy-ros-base-noble, or a desktop variant); not jazzy-ros-core.
ARG ROS_TAG=jazzy
FROM ros:${ROS_TAG}

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV DEBIAN_FRONTEND=noninteractive \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONUNBUFFERED=1

WORKDIR /ws

# 1. System dependencies from the package manifests only, so this layer is rebuilt only when a
#    package.xml changes. The base image already ran `rosdep init`; refresh its index.
#    (Unpinned apt: the versions are those of the ROS/Ubuntu snapshot of the base image.)
COPY src/maglev_core/package.xml /ws/src/maglev_core/package.xml
COPY src/maglev_interfaces/package.xml /ws/src/maglev_interfaces/package.xml
COPY src/maglev_log/package.xml /ws/src/maglev_log/package.xml
COPY src/maglev_sim/package.xml /ws/src/maglev_sim/package.xml
COPY src/maglev_controller/package.xml /ws/src/maglev_controller/package.xml
COPY src/maglev_monitor/package.xml /ws/src/maglev_monitor/package.xml
COPY src/maglev_bringup/package.xml /ws/src/maglev_bringup/package.xml
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends python3-pip \
    && rosdep update --rosdistro "${ROS_DISTRO}" \
    && rosdep install --from-paths src --ignore-src -y --rosdistro "${ROS_DISTRO}" \
    && rm -rf /var/lib/apt/lists/*

# 2. Python packages without an apt/rosdep source on noble (PEP 668: --break-system-packages
#    installs them into /usr/local/lib/python3.12/dist-packages next to the apt ones).
COPY docker/requirements-pip.txt /tmp/requirements-pip.txt
RUN python3 -m pip install --break-system-packages -r /tmp/requirements-pip.txt \
    && python3 -c "import mcap, zstandard, lz4.frame"

# 3. The workspace sources and config, built with colcon against /opt/ros/jazzy.
COPY config/ /ws/config/
COPY src/ /ws/src/
RUN . "/opt/ros/${ROS_DISTRO}/setup.bash" \
    && colcon build --event-handlers console_cohesion+ \
        --build-base /ws/build --install-base /ws/install \
    && rm -rf /ws/build /ws/log

# 4. Smoke test of the built image: the node modules import with Ubuntu's numpy/scipy and the
#    core computes Table 1 and 2 (no DDS traffic, no node started).
RUN . "/opt/ros/${ROS_DISTRO}/setup.bash" && . /ws/install/setup.bash \
    && python3 -c "import maglev_sim.plant_node, maglev_sim.aero_node, maglev_controller.controller_node, maglev_monitor.monitor_node, maglev_log.nodes.recorder_node" \
    && for p in maglev_sim maglev_controller maglev_monitor maglev_bringup; do ros2 pkg executables "$p"; done \
    && ros2 run maglev_bringup maglev tables > /dev/null

COPY --chmod=0755 docker/entrypoint.sh /entrypoint.sh
RUN mkdir -p /data
ENTRYPOINT ["/entrypoint.sh"]
CMD ["bash"]
