"""One simulation driver: the closed loop run chunk by chunk, in lanes, streamed; references,
metrics and result objects."""
