"""The replay node's parameter table (``maglev_replay``)."""
from maglev_interfaces.parameters import Param, ParameterTable

REPLAY = ParameterTable("maglev_replay", [
    Param("input", "string", "", "the log to replay (a .mcap file or a bag directory)"),
    Param("rate", "double", 1.0, "replay speed factor", range=(0.0, 1e6), exclusive_low=True),
    Param("include", "string_array", [], "regexes of the topics replayed (empty: all)"),
    Param("exclude", "string_array", [], "regexes of topics not replayed"),
    Param("start_delay_s", "double", 1.0, "wait before the first message", unit="s (wall)",
          range=(0.0, 1e6)),
    Param("wait_for_subscribers", "string_array", [], "topics (replayed ones, or the /clock "
          "synthesised for a log without one) that must have a subscriber before the replay starts"),
    Param("start_timeout_s", "double", 30.0, "how long to wait for them", unit="s (wall)",
          range=(0.0, 1e6)),
    Param("clock_rate_hz", "double", 100.0, "rate of the republished /clock", unit="Hz",
          range=(0.0, 1e6)),
    Param("progress_period_s", "double", 2.0, "period of the progress log line", unit="s (wall)",
          range=(0.0, 1e6), exclusive_low=True),
    Param("diagnostics_prefix", "string", "replayed: ", "put before the name of every recorded "
          "/diagnostics status replayed, so the recorded monitor's is never taken for a live one's "
          "(\"\" = the recorded names)"),
], summary="republishes a recorded log on its topics, with /clock")
