"""Parameter studies over many parts: the grid of runs, one run as a table row, summaries, tables, checkpoints."""
