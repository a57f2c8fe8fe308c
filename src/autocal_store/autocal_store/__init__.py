"""The lab's memory: the calibration store, run import, history and drift, exports, verification, certificates."""
