"""A node that echoes every calib_interfaces type back, for the interfaces round-trip test.

Messages on `echo/in/<Type>` come back on `echo/out/<Type>`; each action sends one
feedback built from its goal and succeeds with a result built from it; `echo/solve`
answers with the request's fields.
"""

import sys

import rclpy
from rclpy.action import ActionServer
from rclpy.node import Node

from autocal_core.executors import ThreadedExecutor
from calib_interfaces import action, msg, srv

MESSAGES = (msg.RawFrame, msg.TableState, msg.StepEvent, msg.ResidualSummary)


class EchoNode(Node):
    def __init__(self):
        super().__init__("interfaces_echo")
        self._echoes = {}
        for cls in MESSAGES:
            name = cls.__name__
            self._echoes[name] = self.create_publisher(cls, f"echo/out/{name}", 10)
            self.create_subscription(cls, f"echo/in/{name}", self._echoes[name].publish, 10)
        self.create_service(srv.Solve, "echo/solve", self._solve)
        for cls in (action.Home, action.MoveTo, action.Rotate, action.RunProcedure):
            ActionServer(self, cls, f"echo/{cls.__name__}", self._make_execute(cls))

    def _solve(self, request, response):
        response.success = True
        response.message = request.options_yaml
        response.calibration_file = request.output_file
        response.constants_header = request.observation_file
        response.residuals = [msg.ResidualSummary(triad=request.unit_name, kind=request.run_id,
                                                  units=request.procedure_name, observations=7,
                                                  max_abs_residual=[1.0, 2.0, 3.0], flags=[request.procedure_hash])]
        return response

    @staticmethod
    def _make_execute(cls):
        def execute(goal_handle):
            goal = goal_handle.request
            feedback = cls.Feedback()
            result = cls.Result()
            for field in goal.get_fields_and_field_types():
                # Fields shared by goal and feedback/result are copied over; the rest stay default.
                if field in feedback.get_fields_and_field_types():
                    setattr(feedback, field, getattr(goal, field))
                if field in result.get_fields_and_field_types():
                    setattr(result, field, getattr(goal, field))
            if cls is action.MoveTo:
                feedback.inner_position, feedback.outer_position = goal.inner_angle, goal.outer_angle
                result.inner_position, result.outer_position = goal.inner_angle, goal.outer_angle
            if cls is action.Rotate:
                feedback.inner_velocity, feedback.outer_velocity = goal.inner_rate, goal.outer_rate
                feedback.steady = True
                result.message = str(goal.duration)
            if cls is action.RunProcedure:
                feedback.command = goal.procedure_file
                feedback.live_names = [goal.unit_name]
                feedback.live_average = [1.5]
                result.run_directory = goal.output_root
                result.message = goal.procedure_yaml
            goal_handle.publish_feedback(feedback)
            goal_handle.succeed()
            result.success = True
            return result
        return execute


def main():
    rclpy.init(args=sys.argv)
    node = EchoNode()
    executor = ThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
