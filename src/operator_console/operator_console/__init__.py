"""The operator console: the rig in a browser (live state, STOP, manual moves, runs, history)."""
