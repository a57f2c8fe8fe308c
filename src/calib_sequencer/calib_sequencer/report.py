"""The runner's report on ROS: step events on their topic and in the run's bag, the action's feedback, the log."""

from calib_interfaces.action import RunProcedure
from calib_interfaces.msg import StepEvent
from rclpy.serialization import serialize_message

STEP_EVENTS = "calibration/step_events"


class Report:
    """calib_sequencer.run.Report for one run: its node, action goal and run directory."""

    def __init__(self, node, goal_handle, run, files):
        self.node, self.goal_handle, self.run, self.files = node, goal_handle, run, files
        self._last = None
        self._staged = ""

    def event(self, kind, index, message, observation_yaml=""):
        steps = self.run.procedure.steps
        step = steps[index - 1] if 1 <= index <= len(steps) else None
        event = StepEvent(event=kind, index=index, count=len(steps), command=step.command if step else "",
                          step_yaml=step.as_yaml() if step else "", observation_yaml=observation_yaml,
                          message=message)
        event.header.stamp = self.node.get_clock().now().to_msg()
        self.node.step_events.publish(event)
        self.files.recorder.write(self.node.resolve_topic_name(STEP_EVENTS), serialize_message(event),
                                  self.node.get_clock().now().nanoseconds)

    def feedback(self, progress):
        self._last = progress
        self.goal_handle.publish_feedback(RunProcedure.Feedback(
            step_index=progress.step_index, step_count=progress.step_count, command=progress.command,
            elapsed=progress.elapsed, remaining=progress.remaining, state=progress.state,
            live_names=progress.live_names, live_average=progress.live_average,
            run_directory=str(self.files.directory), staged_calibration=self._staged))

    def solved(self, staged_calibration):
        """The early solve succeeded: the feedback names its staged calibration from now on (sent at once)."""
        self._staged = str(staged_calibration)
        if self._last is not None:
            self.feedback(self._last)

    def warning(self, text):
        self.node.get_logger().warning(text)
