"""A STOP pressed on the console is answered though the table's answer to its first request is lost.

Fast DDS drops an answer to a client the server has not matched yet: a rig discovered a moment before, the
table stopped (AB sent), and the page said "table/stop did not answer within 5 s". The console now asks again
each second until an answer comes (a second AB is harmless). Here the table's table/stop service keeps its
first request unanswered (until the test ends) and answers the next ones.
"""

from std_srvs.srv import Trigger

from rostest_support import HeldFirst, wait_for
from test_operator_console_browser import request, start_console


def _stopped(_request, response):
    response.success, response.message = True, "AB sent"
    return response


def test_a_stop_whose_first_answer_is_lost_is_asked_again_and_answered(ros_context, node_processes, tmp_path):
    table = HeldFirst(ros_context, Trigger, "/table/stop", _stopped, "rotary_table")
    try:
        console, url = start_console(node_processes, tmp_path)
        # Until the console's stop client sees the service the page gets 503 no_table at once; this first STOP
        # is held too (the service's first request), the counts start again after it.
        wait_for(lambda: request(url + "api/stop", "POST", {})[0] != 503, 30,
                 message="the console seeing table/stop", processes=[console], interval=0.2)
        table.restart_counts()
        status, answer = request(url + "api/stop", "POST", {})
        assert status == 200, answer
        assert answer["success"] and answer["message"] == "AB sent"
        assert table.requests >= 2
        assert console.alive()
    finally:
        table.close()
