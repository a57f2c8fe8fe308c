"""Bench: the six-position procedure on the simulated rig, its run time against the physical minimum.

The physical minimum is the plan's sum of averaging windows, waits (settling included) and motion-profile
durations at the configured limits; the sequencer should add no idle time of its own (ratio <= 1.05).
Run: source tools/env.sh && python bench/calib_sequencer_runtime.py [procedure] [--keep DIR]
"""

import argparse
import os
import pathlib
import shutil
import sys
import tempfile
import time

import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from rostest_support import free_domain  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("procedure", nargs="?", default="six_position")
    parser.add_argument("--keep", metavar="DIR", help="work directory to keep (default: a temporary one)")
    args = parser.parse_args()

    import rclpy
    from action_msgs.msg import GoalStatus
    from ament_index_python.packages import get_package_share_directory
    from autocal.graph import Graph, dds_environment
    from calib_interfaces.action import RunProcedure
    from autocal_core.actions import SafeActionClient
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from calib_sequencer import plan as plan_module
    from calib_sequencer import procedure as procedure_module
    from calib_sequencer import replay

    work = pathlib.Path(args.keep or tempfile.mkdtemp(prefix="calib_sequencer_bench_"))
    work.mkdir(parents=True, exist_ok=True)
    share = pathlib.Path(get_package_share_directory("calib_sequencer"))
    procedure_path = share / "procedures" / f"{args.procedure}.yaml"
    layout = pathlib.Path(get_package_share_directory("autocal_core"), "layouts", "scc4.yaml")
    params = yaml.safe_load((pathlib.Path(get_package_share_directory("autocal"), "config", "rig.yaml")).read_text())
    sequencer = params["calib_sequencer"]["ros__parameters"]
    sequencer["output_root"] = str(work / "runs")
    sequencer["layout_file"] = str(layout)
    params_file = work / "rig.yaml"
    params_file.write_text(yaml.safe_dump(params))

    limits = procedure_module.table_limits(sequencer["table"], params["rotary_table"]["ros__parameters"])
    timing = plan_module.Timing(**{k: float(sequencer[f"{k}_s"]) for k in ("settle_time", "rate_settle_time",
                                                                           "stop_latency") if f"{k}_s" in sequencer})
    planned = plan_module.validate(procedure_module.load(procedure_path, limits), limits, timing)

    env = dds_environment(domain_id=free_domain())
    os.environ.update({k: v for k, v in env.items() if k.startswith(("RMW_", "FASTRTPS_", "FASTDDS_", "ROS_"))})
    graph = Graph(params_file, work / "logs", env)
    context = Context()
    try:
        graph.start("rig_sim", {"table_link": str(work / "table"), "imu_link": str(work / "imu"),
                                "truth_file": str(work / "truth.yaml"), "layout_file": str(layout)})
        deadline = time.monotonic() + 30
        while not ((work / "table").exists() and (work / "imu").exists()):
            if time.monotonic() > deadline or graph.dead():
                raise SystemExit(f"rig_sim did not open its links; log:\n{graph.log_tail('rig_sim')}")
            time.sleep(0.05)
        graph.start("imu_bridge", {"port": str(work / "imu"), "layout_file": str(layout)})
        graph.start("rotary_table", {"port": str(work / "table")})
        graph.start("calib_solver")
        graph.start("calib_sequencer")

        rclpy.init(context=context)
        node = Node("calib_sequencer_bench", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        client = SafeActionClient(node, RunProcedure, "calibration/run_procedure")
        if not client.wait_for_server(timeout_sec=60):
            raise SystemExit("calibration/run_procedure did not appear")

        def spin_until(future, timeout):
            end = time.monotonic() + timeout
            while not future.done():
                if time.monotonic() > end or graph.dead():
                    raise SystemExit(f"gave up waiting; dead nodes: {graph.dead()}")
                executor.spin_once(timeout_sec=0.05)
            return future.result()

        sent = time.monotonic()
        handle = spin_until(client.send_goal_async(RunProcedure.Goal(procedure_file=str(procedure_path),
                                                                     unit_name="bench")), 30)
        if not handle.accepted:
            raise SystemExit("goal rejected")
        response = spin_until(handle.get_result_async(), planned.procedure.time_limit + 120)
        goal_time = time.monotonic() - sent
        result = response.result
        if response.status != GoalStatus.STATUS_SUCCEEDED:
            print(f"run did not succeed (status {response.status}): {result.message}")
        run = replay.read_run(result.run_directory)
        starts = [t for t, (event, *_) in zip(run.event_times, run.events) if event == 0]
        ends = [t for t, (event, *_) in zip(run.event_times, run.events) if event == 1]
        steps_time = (max(ends) - min(starts)) / 1e9
        print(f"procedure: {args.procedure} ({len(planned.steps)} steps), machine: {os.cpu_count()} cores")
        print(f"physical minimum (windows + waits + motion profiles): {planned.physical_minimum:.2f} s")
        print(f"run time, first step start to last step end:          {steps_time:.2f} s")
        print(f"goal time, sent to result (solve included):           {goal_time:.2f} s")
        print(f"ratio run time / physical minimum:                    {steps_time / planned.physical_minimum:.4f}")
        if args.keep:
            print(f"run directory: {result.run_directory}")
        return 0 if response.status == GoalStatus.STATUS_SUCCEEDED else 1
    finally:
        graph.stop()
        rclpy.try_shutdown(context=context)
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
