"""Between runs the sequencer takes none of the sensor streams (at 1 kHz they cost it half a core per rig and
the bridge one more reader); during a run it takes them, and after it drops them again."""

from rostest_support import ROOT, Command, wait_for

SHORT = ROOT / "src" / "calib_sequencer" / "procedures" / "short.yaml"


def _sequencer_readers(node):
    """The sequencer's subscriptions on /imu/raw_frame and on every data_raw stream, by topic."""
    topics = ["/imu/raw_frame"] + [f"/imu/imu{i}/data_raw" for i in range(1, 5)]
    return {t: [i for i in node.get_subscriptions_info_by_topic(t) if i.node_name.startswith("calib_sequencer")]
            for t in topics}


def test_the_idle_sequencer_reads_the_streams_only_during_a_run(tmp_path, ros_context):
    import rclpy
    node = rclpy.create_node("idle_probe", context=ros_context, start_parameter_services=False)
    up = Command("up", "--sim", cwd=tmp_path)
    run = None
    try:
        wait_for(lambda: "graph running" in up.text, 120, message="the graph", interval=0.1)
        wait_for(lambda: node.count_publishers("/imu/raw_frame") > 0 and node.count_subscribers("/table/state") > 0,
                 60, message="the graph's endpoints", interval=0.1)
        assert not any(_sequencer_readers(node).values()), _sequencer_readers(node)
        run = Command("calibrate", "--attach", "--procedure", SHORT, "--out", tmp_path / "runs", cwd=tmp_path)
        wait_for(lambda: all(_sequencer_readers(node).values()), 120, message="the run's subscriptions",
                 interval=0.1)
        assert run.wait(600) == 0, run.text
        # Dropped at the discovery timer's next tick (0.5 s) once the run is over; seen here after discovery.
        wait_for(lambda: not any(_sequencer_readers(node).values()), 30, message="the subscriptions dropped",
                 interval=0.1)
    finally:
        if run is not None:
            run.kill()
        up.interrupt()
        node.destroy_node()
