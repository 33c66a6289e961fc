"""``clue-drake robot run`` (a robot over rosbridge) and ``clue-drake replay BAG`` (a
recording through the same diagram, open loop); docs/hardware.md."""

import json
import sys
from pathlib import Path

from clue_drake.util.args import int_at_least, non_empty

DEFAULT_SCENARIO = Path(__file__).resolve().parents[2] / "diagrams" / "jackal_ros.yaml"


def register(sub):
    robot = sub.add_parser("robot", help="run the navigation on a robot over rosbridge")
    rsub = robot.add_subparsers(dest="robot_command", metavar="ACTION", required=True)
    r = rsub.add_parser(
        "run", help="run the CLUE loop on a robot (ROS 1 or 2, through rosbridge_server)",
        description="Connects to rosbridge_server (world.ros.host:port of the scenario), builds "
                    "the CLUE diagram on the robot's RGB-D and odometry topics and runs it until "
                    "the agent stops or the step budget ends. Without --enable-motion nothing is "
                    "published: the commands it would send are only printed (a dry run). The "
                    "base is stopped on the way out, on Ctrl-C and on any error, and by the "
                    "watchdog when sensor data or the loop are late (docs/hardware.md).",
        epilog="example: clue-drake robot run --scenario diagrams/jackal_ros.yaml --target chair "
               "--meshcat --enable-motion")
    _common(r)
    r.add_argument("--enable-motion", action="store_true",
                   help="publish velocity commands to the base (default: none are sent)")
    r.set_defaults(func=run_robot)

    p = sub.add_parser(
        "replay", help="run a ROS 1 or ROS 2 bag through the CLUE diagram, open loop",
        description="Reads RGB-D, camera info and odometry from a bag (a ROS 1 .bag file or a "
                    "ROS 2 bag folder) on the scenario's world.ros topics, runs them through the "
                    "same diagram as on the robot, one tick per schedule period of bag time, and "
                    "writes the maps, detections and the plan it would have followed as a "
                    "self-contained HTML recording. Nothing is sent anywhere.",
        epilog="example: clue-drake replay run1.bag --target chair --record run1.html")
    p.add_argument("bag", help="ROS 1 .bag file or ROS 2 bag folder")
    _common(p)
    p.set_defaults(func=replay)


def _common(p) -> None:
    p.add_argument("--scenario", default=str(DEFAULT_SCENARIO),
                   help=f"scenario YAML with world.kind: ros (default diagrams/{DEFAULT_SCENARIO.name})")
    p.add_argument("--scenario-text", default="", metavar="YAML",
                   help="YAML over the scenario file's keys, e.g. \"{world: {ros: {host: jackal.local}}}\"")
    p.add_argument("--target", type=non_empty, help="target object, e.g. 'chair'")
    p.add_argument("--max-steps", type=int_at_least(1), help="step budget")
    p.add_argument("--meshcat", action="store_true", help="show the live maps in Meshcat (localhost)")
    p.add_argument("--record", metavar="FILE.html", help="save a self-contained HTML recording")
    p.add_argument("--json", action="store_true", help="print the outcome as JSON only")


def _scenario(args):
    from clue_drake.sim.scenario import load_scenario, revalidate

    scenario = load_scenario(args.scenario, text=args.scenario_text)
    if args.target is not None:
        scenario.target = args.target
    if args.max_steps is not None:
        scenario.max_steps = args.max_steps
    scenario = revalidate(scenario, args.scenario)
    if scenario.world.kind != "ros":
        raise ValueError(f"{args.scenario}: world.kind is {scenario.world.kind!r}; a robot or a bag needs "
                         "'ros' (see diagrams/jackal_ros.yaml)")
    return scenario


def _meshcat(args):
    if not (args.meshcat or args.record):
        return None
    if args.record and not args.record.lower().endswith((".html", ".htm")):
        raise ValueError(f"--record {args.record}: a recording is written as HTML; the name must end in .html")
    from pydrake.geometry import Meshcat, MeshcatParams

    meshcat = Meshcat(MeshcatParams(host="localhost"))
    print(f"Meshcat: {meshcat.web_url()}", file=sys.stderr)
    return meshcat


def _run_and_report(args, hw, title: str) -> int:
    from clue_drake.hardware.diagram import run_hardware

    if args.record:
        hw.visualizer.StartRecording()
    try:
        out = run_hardware(hw)
    except KeyboardInterrupt:
        print("clue-drake: interrupted; the base was sent a stop", file=sys.stderr)
        return 130
    nav, commands = out["navigator"], out["commands"]
    summary = {"stop_reason": out["stop_reason"], "steps": out["steps"], "target": hw.target_category,
               "start": out["start"], "final_pose": out["trajectory"][-1].tolist(),
               "candidates": sum(kind == "candidate" for _, kind, _ in nav.events),
               "accepted": [list(map(float, position)) for _, kind, position in nav.events if kind == "accept"],
               "commands": len(commands),
               "max_speed_commanded": max((abs(v) for _, v, _ in commands), default=0.0),
               "sent": hw.transport is not None,
               "stage_ms": {k: round(v, 3) for k, v in out["stage_ms"].items()}}
    if args.record:
        from clue_drake.viz.recording import save_recording_html

        hw.visualizer.StopRecording()
        save_recording_html(hw.meshcat, args.record, caption=hw.visualizer.caption(title, [
            f"{summary['stop_reason']} after {summary['steps']} ticks, {summary['candidates']} target "
            f"candidate(s), {len(summary['accepted'])} accepted", "robot: the orange box"]))
        print(f"recording: {args.record}", file=sys.stderr)
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(f"{title}: {summary['stop_reason']} after {summary['steps']} ticks; "
              f"{summary['commands']} commands ({'sent' if summary['sent'] else 'not sent'})")
    return 0


def replay(args) -> int:
    from clue_drake.hardware.bag import read_bag
    from clue_drake.hardware.diagram import build_hardware_diagram, required_images

    scenario = _scenario(args)
    frames = read_bag(args.bag, scenario.world.ros, required=required_images(scenario),
                      period=scenario.schedule.period)
    hw = build_hardware_diagram(scenario, frames, meshcat=_meshcat(args))
    return _run_and_report(args, hw, f"replay of {Path(args.bag).name} \u2192 {hw.target_category}")


def run_robot(args) -> int:
    from clue_drake.hardware.bridge import RosBridgeTransport
    from clue_drake.hardware.diagram import build_hardware_diagram, required_images

    scenario = _scenario(args)
    ros = scenario.world.ros
    meshcat = _meshcat(args)
    transport = RosBridgeTransport(ros, required=required_images(scenario), enable_motion=args.enable_motion)
    transport.connect()
    try:
        if ros.topics.camera_info and transport.frames.wait_intrinsics(ros.connect_timeout) is None:
            raise ValueError(f"{ros.topics.camera_info}: no camera_info within {ros.connect_timeout:g} s "
                             "(world.ros.topics.camera_info; empty: the scenario's camera)")
        hw = build_hardware_diagram(scenario, transport.frames,
                                    transport=transport if args.enable_motion else None, meshcat=meshcat)
        if not args.enable_motion:
            print("motion off: no command is sent (--enable-motion sends them)", file=sys.stderr)
        return _run_and_report(args, hw, f"{ros.host}:{ros.port} \u2192 {hw.target_category}")
    finally:
        transport.close()
