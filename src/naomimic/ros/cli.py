"""``naomimic ros``: the ROS 1 node's command line (see `naomimic.ros.node`).

ROS 1's Python packages (rospy, tf2_ros, sensor_msgs) are Debian's, built for /usr/bin/python3: the
node runs from a virtual environment made by ``/usr/bin/python3 -m venv --system-site-packages`` with
naomimic installed into it. Elsewhere the command says so and exits with status 3.
"""

from __future__ import annotations

import argparse
import sys

from naomimic.cli import RATE, Parser
from naomimic.robot.description import VERSIONS

EXIT_NO_ROS = 3


def register(subparsers: argparse._SubParsersAction, parents: dict | None = None) -> None:
    """Add the ``ros`` command to the ``naomimic`` command's subparsers (``parents``: unused, the
    shared option groups of `naomimic.cli`)."""
    p = subparsers.add_parser("ros", help="ROS 1 node: openni_tracker TF -> /joint_states (and naoqi_driver)",
                              description="Imitate openni_tracker's TF frames live: publishes sensor_msgs/JointState "
                                          "on joint_states and, where naoqi_bridge_msgs is installed, "
                                          "JointAnglesWithSpeed on joint_angles. Options override the ROS parameters.")
    p.add_argument("--robot", choices=VERSIONS, help="NAO H25 version (default: ~robot_version, else v6)")
    p.add_argument("--rate", type=RATE, help="publishing rate, Hz (default: ~rate, else 30)")
    p.add_argument("--user", type=int, help="openni user id to imitate (default: ~user, else the tracked one)")
    p.add_argument("ros_args", nargs="*", metavar="NAME:=VALUE",
                   help="ROS remappings and private parameters, e.g. joint_states:=/nao/joint_states _smoothing:=false")
    p.set_defaults(run=_run)


def _run(args: argparse.Namespace) -> int:
    try:
        from naomimic.ros import node
    except ImportError as error:
        print(f"naomimic ros: {error} in {sys.executable}: run the node from a virtual environment made by "
              "`/usr/bin/python3 -m venv --system-site-packages` with Debian's ros-core python3-rospy "
              "python3-tf2-ros python3-sensor-msgs installed (see README)", file=sys.stderr)
        return EXIT_NO_ROS
    return node.run(args.robot, args.rate, None if args.user is None else str(args.user), args.ros_args)


def main(argv: list[str] | None = None) -> int:
    """``python -m naomimic.ros.cli [options]``: the node alone, as ``naomimic ros``."""
    parser = Parser(prog="naomimic")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["ros", *(sys.argv[1:] if argv is None else argv)])
    return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
