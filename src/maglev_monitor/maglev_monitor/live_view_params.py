"""The live view's parameter table (``maglev_live_view``)."""
from maglev_interfaces import contract
from maglev_interfaces.parameters import Param, ParameterTable, run_id_param

LIVE_VIEW = ParameterTable("maglev_live_view", [
    Param("host", "string", "127.0.0.1", "address the Foxglove WebSocket server listens on "
          "(0.0.0.0: every interface; a viewer on another machine needs that)"),
    Param("port", "integer", 8765, "TCP port of the Foxglove WebSocket server (0: a free one, "
          "said in the log and on /diagnostics)", range=(0, 65535)),
    Param("viewer_backlog", "integer", 4096, "messages queued per viewer; when a viewer's queue "
          "is full its oldest message is dropped (that viewer only) and the overflow counted",
          range=(16, 10**7)),
    Param("reader_depth", "integer", 1000, "reader queue depth of the 1 kHz streams (read best "
          "effort: never acknowledged, the loop never waits for the live view)", range=(1, 10**7)),
    Param("batch_period_s", "double", 0.02, "messages are taken in batches, one wake-up per "
          "period (a viewer needs no more than 50 frames a second)", unit="s (wall)",
          range=(0.0, 1.0)),
    Param("diagnostics_period_s", "double", 1.0, "period of /diagnostics", unit="s (wall)",
          range=(0.0, 1e6), exclusive_low=True),
    Param("stats_file", "string", "", "JSON with what was served, written every diagnostics "
          "period and at exit (\"\" = none)"),
    Param("n_cars", "integer", 1, "cars of the train served (every car's contract topics under "
          "/maglev/car{i}/)", range=(1, contract.MAX_CARS)),
    run_id_param(),
], summary="serves the running system to Foxglove over the Foxglove WebSocket protocol")
