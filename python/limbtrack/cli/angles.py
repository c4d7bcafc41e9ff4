"""``limbtrack angles``: an estimate's or a truth's joint angles as clinical angles."""

from __future__ import annotations

import argparse

from limbtrack.cli.common import add_model, check_writes, command, model_input


def add_parser(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``angles``."""
    ang = command(
        commands,
        "angles",
        help="convert joint angles into clinical angles (ISB)",
        description=("Convert the joint angles of an estimate or a ground truth into the ISB "
        "recommendations (Wu et al. 2002 and 2005), in degrees: for each arm the "
        "humerothoracic Y-X-Y plane of elevation, elevation (from the downward vertical) "
        "and axial rotation, elbow flexion and forearm pronation; for full-body also the "
        "pelvis in the lab, the trunk on the pelvis and each leg's hip, knee and ankle "
        "(Z-X-Y). A body's angles carry their side (l_, r_); a left joint's are mirrored, so "
        "that an angle has the same sign on both sides. An estimate's standard deviations "
        "are propagated by the unscented transform into '<angle>_std' columns, its joint "
        "angles' errors taken as independent. The model must be one whose segments the "
        "conversion knows: arm5, arm5-left, upper-body, full-body, or a model with the "
        "joint tree of one of them (lengths and names may differ)."),
        epilog="examples:\n  limbtrack angles est.csv --convention isb -o est.isb.csv\n"
        "  limbtrack angles truth.csv -o truth.isb.csv\n"
        "  limbtrack angles body.csv --model full-body -o body.isb.csv",
    )
    ang.add_argument("trajectory", metavar="FILE",
                     help="estimate or ground truth (.csv or .parquet; '-' for stdin)")
    add_model(ang, of_file=True)
    ang.add_argument("--convention", choices=["isb"], default="isb",
                     help="the angles to give (default: isb)")
    ang.add_argument("-o", "--output", default="-", metavar="OUT.csv",
                     help="where to write the angles, CSV or .parquet (default: standard "
                     "output)")
    ang.set_defaults(run=_angles)


def _angles(args: argparse.Namespace) -> int:
    from limbtrack.body.model import load_model
    from limbtrack.evaluation.clinical import clinical_angles, isb_chain, save_angles
    from limbtrack.io.recording import load_trajectory, model_of

    check_writes([("the angles", args.output)],
                 [("the trajectory", args.trajectory), model_input(args.model)])
    given = load_model(args.model) if args.model is not None else None
    if given is not None:
        # Before the file is read: a model the conversion does not know fails any file.
        isb_chain(given)
    trajectory = load_trajectory(args.trajectory, given)
    model = given or model_of(trajectory)
    save_angles(args.output, clinical_angles(model, trajectory, args.convention))
    return 0
