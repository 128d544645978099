"""``visograsp gripper``: bring up a Robotiq 2F-85 through the URCap socket on the UR controller.

* ``visograsp gripper --host H [--port P] activate`` resets and activates the gripper (the fingers
  travel their stroke once) and waits until ``STA`` reads 3.
* ``... open [--width M]`` / ``... close [--force N]`` start a move and wait until the fingers stop.
* ``... status [--json]`` prints the registers: ``{"activated", "position" (0-255), "object_detected",
  "fault", ...}``.

Exit codes: 0 done, 1 the gripper did not answer or reported a fault, 2 bad arguments.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from drivers.robotiq.gripper import Activation, RobotiqConfig, RobotiqGripper
from drivers.robotiq.urcap import URCAP_PORT, UrcapClient, UrcapError

EXIT_DEVICE = 1
POLL_S = 0.05
"""Interval between register reads while waiting (s)."""


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text}")
    return value


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port must lie in 1..65535, got {value}")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``gripper``."""
    parser = subparsers.add_parser("gripper", help="activate, open, close or read a Robotiq 2F-85 (URCap)")
    parser.add_argument("--host", required=True, help="the UR controller's address (the URCap runs there)")
    parser.add_argument("--port", type=_port, default=URCAP_PORT, help=f"URCap socket port ({URCAP_PORT})")
    parser.add_argument("--timeout", type=_positive, default=10.0, help="longest wait for the gripper (s)")
    sub = parser.add_subparsers(dest="gripper_command", metavar="ACTION")
    sub.required = True
    sub.add_parser("activate", help="reset and activate; waits until activated")
    opening = sub.add_parser("open", help="open (fully, or to --width) and wait until the fingers stop")
    opening.add_argument("--width", type=_positive, default=None, help="opening between the fingertips (m)")
    closing = sub.add_parser("close", help="close with a force limit and wait until the fingers stop")
    closing.add_argument("--force", type=_positive, default=40.0, help="grip force (N, 20..235)")
    status = sub.add_parser("status", help="print the gripper's registers")
    status.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=run_gripper)


def run_gripper(args: argparse.Namespace) -> int:
    """Run one gripper action; see the module docstring."""
    client = UrcapClient(args.host, args.port, timeout_s=min(args.timeout, 2.0))
    config = RobotiqConfig(activation_timeout_s=args.timeout)
    gripper = RobotiqGripper(client, config)
    try:
        client.connect()
        if args.gripper_command == "activate":
            return _activate(gripper, args.timeout)
        if args.gripper_command in ("open", "close"):
            return _move(gripper, args)
        return _print_status(gripper, as_json=args.json)
    except UrcapError as exc:
        print(f"visograsp: gripper at {args.host}:{args.port}: {exc}", file=sys.stderr)
        return EXIT_DEVICE
    finally:
        client.close()


def _activate(gripper: RobotiqGripper, timeout_s: float) -> int:
    state = gripper.start_activation()
    deadline = time.monotonic() + timeout_s
    while state not in (Activation.ACTIVE, Activation.FAILED) and time.monotonic() < deadline:
        time.sleep(POLL_S)
        state = gripper.poll_activation()
    if state is not Activation.ACTIVE:
        fault = gripper.fault()
        print(f"visograsp: gripper not activated: {fault.message if fault else state.value}", file=sys.stderr)
        return EXIT_DEVICE
    print("gripper activated")
    return _print_status(gripper, as_json=False)


def _move(gripper: RobotiqGripper, args: argparse.Namespace) -> int:
    if args.gripper_command == "open":
        gripper.open(args.width)
    else:
        gripper.close(args.force)
    deadline = time.monotonic() + args.timeout
    while gripper.is_moving():
        if time.monotonic() > deadline:
            print(f"visograsp: gripper still moving after {args.timeout} s", file=sys.stderr)
            return EXIT_DEVICE
        time.sleep(POLL_S)
    fault = gripper.fault()
    if fault is not None:
        print(f"visograsp: gripper fault: {fault.message}", file=sys.stderr)
        return EXIT_DEVICE
    return _print_status(gripper, as_json=False)


def _print_status(gripper: RobotiqGripper, *, as_json: bool) -> int:
    status = gripper.status()
    if as_json:
        print(json.dumps(status.to_dict()))
    else:
        print(
            f"activated {status.activated} (STA {status.status})  position {status.position} "
            f"(requested {status.requested_position})  width {status.width_m * 1000:.1f} mm  "
            f"object {'detected' if status.object_detected else 'none'} (OBJ {status.object_status})  "
            f"fault {status.fault}"
        )
    return EXIT_DEVICE if status.fault else 0
