"""`trusstouch rig collect`: record a dataset with a real gripper on a rig."""

from __future__ import annotations

import argparse

from trusstouch.cli.serve_commands import tls_files
from trusstouch.cli.sim_commands import stopped
from trusstouch.drivers import keys
from trusstouch.drivers.gripper_client import ZenohGripper
from trusstouch.drivers.operator_rig import OperatorRig
from trusstouch.drivers.rig_client import ZenohRig
from trusstouch.drivers.rig_collection import rig_collect
from trusstouch.drivers.session import open_session, wait_for_token
from trusstouch.sim.gripper_description import load_gripper
from trusstouch.skills.catalogue import load_catalogue
from trusstouch.skills.dataset import RigSource
from trusstouch.skills.rig_interface import CollectionStopped, Rig

DRIVER_WAIT_S = 10.0


def collect_command(args: argparse.Namespace) -> int:
    catalogue = load_catalogue(args.catalogue)
    target = catalogue.target_set(args.target_set)
    description = load_gripper(args.gripper)
    members = [m.strip() for m in args.members.split(",")] if args.members else None
    parts = f"{args.out}.parts"
    with open_session("client", connect=args.driver, tls=tls_files(args)) as session:
        gripper = ZenohGripper(
            args.robot, args.gripper_id, session=session, timeout_s=args.grasp_timeout
        )
        rig: Rig
        if args.prompt:
            log_path = args.out.with_name(args.out.name + ".operator.jsonl")
            rig = OperatorRig(args.rig or "hand-turned", log_path)
        else:
            rig = ZenohRig(args.rig or args.robot, session)
        source = RigSource(
            gripper_serial=args.gripper_serial,
            rig=rig.name,
            aoa_mode=rig.mode,
            driver=f"{args.robot}/{args.gripper_id}",
            notes=args.notes,
            retries=args.retries,
        )
        try:
            _wait_for(gripper, args)
            if isinstance(rig, ZenohRig):
                rig.wait_alive(DRIVER_WAIT_S)
            r = rig_collect(
                catalogue,
                target,
                description,
                gripper,
                rig,
                args.out,
                args.grasps_per_aoa,
                source,
                members=members,
                grasp_timeout_s=args.grasp_timeout,
            )
        except (CollectionStopped, ConnectionError) as e:
            stopped(parts, f"stopped: {e}")
            return 1
        except KeyboardInterrupt:
            stopped(parts, "interrupted")
            return 130
    if r.elapsed_s == 0.0:
        print(f"{r.path}: already complete ({r.stored} grasps)")
        return 0
    print(
        f"{r.path}: {r.stored} grasps of {r.pairs} pairs stored ({r.resumed_pairs} pairs "
        f"resumed), {r.skipped} skipped after {args.retries} retries, {r.faulty_tries} faulty "
        f"tries in this run, {r.elapsed_s:.1f} s"
    )
    return 0


def _wait_for(gripper: ZenohGripper, args: argparse.Namespace) -> None:
    """Wait for the gripper's driver to be there."""
    token = keys.gripper_alive(args.robot, args.gripper_id)
    if not wait_for_token(gripper.session, token, DRIVER_WAIT_S):
        raise ConnectionError(
            f"no gripper driver {args.robot}/{args.gripper_id} answers on {', '.join(args.driver)}"
        )
