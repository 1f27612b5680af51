"""The recorder's parameter table (``maglev_recorder``)."""
from maglev_interfaces import contract
from maglev_interfaces.parameters import Param, ParameterTable, run_id_param

#: the topics recorded by default (regexes of fully qualified names)
DEFAULT_INCLUDE = [r"(/.+)?/maglev/.*", r"/diagnostics", r"/clock"]

RECORDER = ParameterTable("maglev_recorder", [
    Param("output", "string", "", "bag directory or .mcap path (\"\" or DIR/: a new "
          "maglev_<date-time> there)"),
    Param("include", "string_array", DEFAULT_INCLUDE, "regexes of the topics recorded"),
    Param("exclude", "string_array", [], "regexes of topics not recorded"),
    Param("compression", "string", "zstd", "chunk compression", choices=("zstd", "lz4", "none")),
    Param("chunk_size_bytes", "integer", 1024 * 1024, "a chunk is written when it holds this "
          "much", unit="B", range=(1024, 2**31 - 1)),
    Param("max_bag_size_bytes", "integer", 0, "split the bag into a new file of its directory once the "
          "file holds this much (as ros2 bag record --max-bag-size; 0: never)", unit="B",
          range=(0, 2**62)),
    Param("max_bag_duration_s", "double", 0.0, "split the bag once a file's messages span this much "
          "time (as ros2 bag record --max-bag-duration; 0: never)", unit="s", range=(0.0, 1e9)),
    Param("flush_period_s", "double", 1.0, "the open chunk is written at least this often (at most "
          "this much is lost to a SIGKILL)", unit="s (wall)", range=(0.0, 1e6), exclusive_low=True),
    Param("discovery_period_s", "double", 0.5, "how often new topics are looked for",
          unit="s (wall)", range=(0.0, 1e6), exclusive_low=True),
    Param("batch_period_s", "double", 0.01, "messages are taken in batches, one wake-up per "
          "period", unit="s (wall)", range=(0.0, 1.0)),
    Param("sensor_depth", "integer", 10000, "reader queue depth of the 1 kHz streams",
          range=(1, 10**7)),
    Param("stats_file", "string", "", "JSON with the per-topic counts and matched publishers "
          "(\"\" = none)"),
    Param("ack_period_s", "double", 0.0, "at most one acknowledgement per this wall time (0: after "
          "every batch); the last batch is always acknowledged", unit="s (wall)", range=(0.0, 1e6)),
    Param("diagnostics_period_s", "double", 1.0, "period of /diagnostics", unit="s (wall)",
          range=(0.0, 1e6), exclusive_low=True),
    Param("n_cars", "integer", 1, "cars of the train recorded: every car's contract topics are "
          "subscribed from the start (/maglev/car{i}/...), /clock is written from car 1's gaps",
          range=(1, contract.MAX_CARS)),
    run_id_param(),
], summary="records every contract topic to a rosbag2-style MCAP bag, losslessly")
