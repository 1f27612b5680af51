"""The plant's exit statuses (plain Python: ``maglev run`` reads them without ROS). What each
means is in docs/interfaces.md ("Exit statuses of the plant")."""

EXIT_OK = 0
EXIT_CONFIG = 2
EXIT_TIMEOUT = 3
#: the state became non-finite: no result of the run can be trusted
EXIT_DIVERGED = 4
#: the history could not be written on (a full disk): the run stopped there
EXIT_DISK = 5
#: the run stopped on a magnet lock (``stop_on_lock_s``): the vehicle failed; its history and
#: summary hold the run up to there (``maglev run`` reports it as the run's outcome, exit 0)
EXIT_LOCKED = 6
