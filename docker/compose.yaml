# The maglev closed loop on ROS 2 Jazzy, one container per node: plant, aero, four PD
# controllers (one per frame), the stability monitor and an MCAP recorder. These are the
# nodes `ros2 launch maglev_bringup maglev.launch.py` starts, plus the monitor and the recorder,
# with the same node names and params files from config/.
#
#   docker compose -f docker/compose.yaml up --build       # build the image, run until stopped
#   ROS_DOMAIN_ID=7 MAGLEV_BAG=run2 docker compose -f docker/compose.yaml up
#   docker compose -f docker/compose.yaml down             # SIGINT to every node (see below)
#
# Image: docker/Dockerfile with the repository root as build context (`context: ..` is
# relative to this file, `dockerfile:` to the context). All services use the same image.
#
# Networking and DDS discovery (Fast DDS, Jazzy's default RMW):
#   network_mode: host, ipc: host, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
#   - The containers share the host's network stack, so their loopback is one and the same:
#     LOCALHOST discovery finds every node of every container (and ROS 2 tools run on the host
#     with the same ROS_DOMAIN_ID), and no DDS traffic leaves the machine.
#   - Fast DDS decides "same host" from the network interfaces; with a shared network stack it
#     moves data over shared memory, which works only if the containers share /dev/shm, hence
#     ipc: host (without it discovery succeeds but no data arrives). The containers run as root,
#     so host processes of another user cannot open their segments: run host-side tools as root
#     or with FASTDDS_BUILTIN_TRANSPORTS=UDPv4.
#   - Linux hosts only (Docker Desktop's host networking differs). Alternative, not used here:
#     drop network_mode and ipc, keep compose's default bridge network and set
#     ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET; each container then has its own IP and loopback,
#     discovery is by multicast on the bridge subnet, data over UDP, invisible to the host.
#   - One ROS_DOMAIN_ID for all services, default 42, from the environment.
#
# Stopping: `ros2 run` does not pass SIGTERM on to the node it starts. Each container therefore
# runs under Docker's init (tini) with TINI_KILL_PROCESS_GROUP=1 and stop_signal SIGINT: the
# stop signal goes to the whole process group (ros2 run and the node), the nodes shut down as
# on Ctrl-C and the recorder closes its bag; after stop_grace_period Docker kills them.
#
# Data: the recorder writes a new bag directory /data/maglev_<date-time> per run, or
# /data/$MAGLEV_BAG when set (it refuses one that exists), with metadata.yaml and the MCAP file
# inside, on the bind mount ${MAGLEV_DATA_DIR:-../out/docker} (relative to this file:
# <repo>/out/docker, git-ignored; created by Docker, owned by root).

name: maglev

x-maglev: &maglev
  image: maglev-ros:${ROS_TAG:-jazzy}
  build:
    context: ..
    dockerfile: docker/Dockerfile
    args:
      ROS_TAG: ${ROS_TAG:-jazzy}
  network_mode: host
  ipc: host
  init: true
  stop_signal: SIGINT
  stop_grace_period: 15s
  restart: "no"
  environment:
    ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-42}
    ROS_AUTOMATIC_DISCOVERY_RANGE: ${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
    RMW_IMPLEMENTATION: rmw_fastrtps_cpp
    TINI_KILL_PROCESS_GROUP: "1"
    PYTHONUNBUFFERED: "1"
    RCUTILS_COLORIZED_OUTPUT: "0"

services:
  # Started last (depends_on), like `maglev run` does: in lock-step it waits up to
  # startup_timeout_s for the controllers' first voltages.
  plant:
    <<: *maglev
    # ack_from: the participants, by name, the plant starts with (each on the graph and matched
    # by every step publisher it subscribes to) and never runs more than its window ahead of
    # (no step unrecorded)
    command: [ros2, run, maglev_sim, plant, --ros-args,
              -r, "__node:=maglev_plant",
              --params-file, /ws/config/maglev_params.yaml,
              -p, "ack_from:=[maglev_recorder, maglev_monitor]"]
    depends_on: [aero, controller1, controller2, controller3, controller4, monitor, recorder]

  aero:
    <<: *maglev
    command: [ros2, run, maglev_sim, aero, --ros-args,
              -r, "__node:=maglev_aero",
              --params-file, /ws/config/maglev_params.yaml]

  controller1:
    <<: *maglev
    command: [ros2, run, maglev_controller, pd, --ros-args,
              -r, "__node:=maglev_pd_frame1",
              --params-file, /ws/config/controller_pd.yaml, -p, "frame:=1"]

  controller2:
    <<: *maglev
    command: [ros2, run, maglev_controller, pd, --ros-args,
              -r, "__node:=maglev_pd_frame2",
              --params-file, /ws/config/controller_pd.yaml, -p, "frame:=2"]

  controller3:
    <<: *maglev
    command: [ros2, run, maglev_controller, pd, --ros-args,
              -r, "__node:=maglev_pd_frame3",
              --params-file, /ws/config/controller_pd.yaml, -p, "frame:=3"]

  controller4:
    <<: *maglev
    command: [ros2, run, maglev_controller, pd, --ros-args,
              -r, "__node:=maglev_pd_frame4",
              --params-file, /ws/config/controller_pd.yaml, -p, "frame:=4"]

  # It learns the control rate, delay and vehicle file from the plant's /maglev/loop.
  monitor:
    <<: *maglev
    command: [ros2, run, maglev_monitor, monitor, --ros-args,
              -r, "__node:=maglev_monitor",
              --params-file, /ws/config/maglev_params.yaml]

  recorder:
    <<: *maglev
    command: [ros2, run, maglev_monitor, recorder, --ros-args,
              -r, "__node:=maglev_recorder",
              -p, "output:=/data/${MAGLEV_BAG:-}"]
    volumes:
      - ${MAGLEV_DATA_DIR:-../out/docker}:/data
