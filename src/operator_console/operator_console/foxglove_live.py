"""The --foxglove option: the table state and the sensor frames on a Foxglove WebSocket server (foxglove-sdk), JSON."""

import time

TABLE_SCHEMA = {"type": "object", "properties": {
    "connected": {"type": "boolean"}, "homed": {"type": ["boolean", "null"]}, "moving": {"type": "boolean"},
    "inner_position": {"type": "number"}, "outer_position": {"type": "number"},
    "inner_velocity": {"type": "number"}, "outer_velocity": {"type": "number"},
    "outer_wrap": {"type": "number"}, "active_goal": {"type": "string"}}}
FRAME_SCHEMA = {"type": "object", "properties": {
    "sample_counter": {"type": "integer"}, "lost_frames": {"type": "integer"},
    "values": {"type": "object", "additionalProperties": {"type": ["number", "null"]}}}}


class FoxgloveLive:
    """A Foxglove server on host:port with /table/state and /imu/raw_frame; a message is built only when watched."""

    def __init__(self, host="127.0.0.1", port=8765):
        import foxglove
        self.server = foxglove.start_server(name="autocal", host=host, port=port)
        self.port = self.server.port
        self.table = foxglove.Channel("/table/state", schema=TABLE_SCHEMA)
        self.frames = foxglove.Channel("/imu/raw_frame", schema=FRAME_SCHEMA)

    def on_table(self, msg, homed):
        if self.table.has_sinks():
            self.table.log({"connected": bool(msg.connected), "homed": homed,
                            "moving": bool(msg.inner_moving or msg.outer_moving),
                            "inner_position": msg.inner_position, "outer_position": msg.outer_position,
                            "inner_velocity": msg.inner_velocity, "outer_velocity": msg.outer_velocity,
                            "outer_wrap": msg.outer_wrap, "active_goal": msg.active_goal}, log_time=time.time_ns())

    def on_frame(self, names, values, counter, lost_frames):
        if self.frames.has_sinks():
            self.frames.log({"sample_counter": int(counter), "lost_frames": int(lost_frames),
                             "values": {n: (v if v == v and abs(v) != float("inf") else None)
                                        for n, v in zip(names, values)}}, log_time=time.time_ns())

    def stop(self):
        self.server.stop()
