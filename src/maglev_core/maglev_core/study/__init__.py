"""Design studies over many configurations: stability maps, robust (Monte-Carlo) studies,
and the engines that run them (serial, local processes, Dask)."""
