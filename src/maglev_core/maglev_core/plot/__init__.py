"""Every figure and axis label (matplotlib, imported only when a plot is asked for)."""
