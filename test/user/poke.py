# mypy: disable-error-code="no-untyped-call"
"""A user at the ROS 2 CLI while the loop runs, as one process (``python poke.py``).

``--times`` times: create a context and a node (a new DDS participant, as each ``ros2 param``
call is), call the controller's and the plant's parameter services (list, describe, get; set
the controller's ``kp`` to its own value, and the plant's first writable numeric parameter to
its own value), subscribe to ``/joint_states`` for ``--listen-s`` seconds, destroy the node and
the context.  Prints one JSON object: per round the wall-time span and what each call returned.
ROS_DOMAIN_ID comes from the environment.  Exit 0 if every call answered, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterType
from rclpy.context import Context
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

TIMEOUT_S = 10.0
_NUMERIC = (ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_INTEGER)


def call(ex: Any, future: Any) -> Any:
    ex.spin_until_future_complete(future, timeout_sec=TIMEOUT_S)
    if not future.done():
        raise TimeoutError("no answer within 10 s")
    return future.result()


def poke_node(node: Node, ex: Any, target: str, gain: str | None) -> dict[str, Any]:
    """list, describe, get, and set ``gain`` (or the first writable numeric one) to itself."""
    client = AsyncParameterClient(node, target)
    if not client.wait_for_services(timeout_sec=TIMEOUT_S):
        raise TimeoutError(f"{target}: parameter services not there within 10 s")
    names = list(call(ex, client.list_parameters()).result.names)
    described = call(ex, client.describe_parameters(names)).descriptors
    if gain is None:  # the first writable numeric parameter other than use_sim_time
        gain = next((d.name for d in described if not d.read_only and d.type in _NUMERIC
                     and d.name != "use_sim_time"), None)
    got = {n: v for n, v in zip(names, call(ex, client.get_parameters(names)).values,
                                strict=True)}
    out: dict[str, Any] = {"listed": len(names), "described": len(described), "set": gain}
    if gain is not None:
        value = parameter_value_to_python(got[gain])
        result = call(ex, client.set_parameters([Parameter(gain, value=value)])).results[0]
        out["set_ok"] = bool(result.successful)
        out["set_reason"] = result.reason
        out["value"] = value
    return out


def one_round(listen_s: float) -> dict[str, Any]:
    t0 = time.time_ns()
    ctx = Context()
    rclpy.init(context=ctx)
    node = Node(f"poke_{t0 % 1_000_000}", context=ctx)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    out: dict[str, Any] = {"start_ns": t0}
    try:
        out["controller"] = poke_node(node, ex, "/controller", "kp")
        out["plant"] = poke_node(node, ex, "/plant", None)
        count = [0]
        node.create_subscription(JointState, "/joint_states",
                                 lambda _m: count.__setitem__(0, count[0] + 1),
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        t_end = time.monotonic() + listen_s
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=min(0.05, max(t_end - time.monotonic(), 0.0)))
        out["joint_states"] = count[0]
    except (TimeoutError, RuntimeError) as err:
        out["error"] = str(err)
    finally:
        ex.remove_node(node)
        node.destroy_node()
        ex.shutdown(timeout_sec=1.0)
        ctx.try_shutdown()
        out["end_ns"] = time.time_ns()
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--times", type=int, default=10)
    parser.add_argument("--listen-s", type=float, default=1.0)
    args = parser.parse_args()
    rounds = [one_round(args.listen_s) for _ in range(args.times)]
    print(json.dumps({"rounds": rounds}))
    return 0 if all("error" not in r for r in rounds) else 1


if __name__ == "__main__":
    sys.exit(main())
