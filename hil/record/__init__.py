"""The per-tick record and its consumers: the row layout and stream, the MCAP log (write, read,
salvage), the recorder process, live telemetry and the figure of merit."""
