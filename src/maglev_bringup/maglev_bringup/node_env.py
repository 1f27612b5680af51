"""What ``maglev run`` and the launch file give the nodes besides their parameters: the Fast DDS
profile (config/fastdds.xml) and the niceness of the loop's consumers."""
from __future__ import annotations

#: the Fast DDS profile of the nodes (config/fastdds.xml: the writers' nack suppression and
#: heartbeat), given unless the user names a profile of their own
FASTDDS_PROFILE = "fastdds.xml"
#: the variables Fast DDS reads its profile file from (2.x, 3.x)
FASTDDS_PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def fastdds_profile(env) -> str | None:
    """The Fast DDS profile file the nodes get: the user's (either of
    :data:`FASTDDS_PROFILE_VARS`), else the shipped ``config/fastdds.xml``, else None."""
    for v in FASTDDS_PROFILE_VARS:
        if env.get(v):
            return env[v]
    from maglev_core.model.params import default_config_dir
    path = default_config_dir() / FASTDDS_PROFILE
    return str(path) if path.is_file() else None


#: the consumers of the loop's streams that yield to it (they follow it within the
#: acknowledgement window). Not the recorder: its DDS threads must keep up with discovery and
#: the transport (at nice +5 under a loaded CI machine it matched an outside controller's writer
#: after that controller's first answers, and the log missed them)
CONSUMERS = ("monitor", "live_view")
#: how much lower than the loop they run at normal scheduling (nice +N, what any user may do):
#: on a saturated machine the loop takes a core first and they lag within the window (the plant
#: waits for their acknowledgements, nothing is lost); with CPU to spare it changes nothing.
CONSUMER_NICE = 5


def consumer_nice(name: str, rt: int = 0) -> int:
    """The niceness ``maglev run`` (and the launch file) gives node ``name`` over its own:
    :data:`CONSUMER_NICE` for a consumer of the loop when the loop runs at normal scheduling
    (``rt`` 0), else 0."""
    return CONSUMER_NICE if name in CONSUMERS and not rt else 0
