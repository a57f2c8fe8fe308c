name: offline_recording
duration_s: 215.55635671361182
pose:
- 0.0
- 0.0
