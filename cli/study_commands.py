"""`trusstouch study classifiers | recognition`."""

from __future__ import annotations

import argparse


def classifiers(args: argparse.Namespace) -> int:
    from trusstouch.studies.classifier_report import write_classifier_report
    from trusstouch.studies.classifier_study import run_classifier_study

    doc = run_classifier_study(
        args.dataset,
        args.out_dir,
        rounds=args.rounds,
        seed=args.seed,
        workers=args.workers,
        scheduler=args.scheduler,
    )
    print(write_classifier_report(doc, args.out_dir))
    return 0


def recognition(args: argparse.Namespace) -> int:
    from trusstouch.cli.sim_commands import conditions
    from trusstouch.studies.recognition_report import write_recognition_report
    from trusstouch.studies.recognition_study import run_recognition_study

    rec = run_recognition_study(
        args.dataset,
        args.out_dir,
        taus=args.taus,
        closed_loop=False if args.no_closed_loop else None,
        conditions=lambda base: conditions(
            base,
            args.closed_loop_jitter,
            args.closed_loop_jitter_scale,
            args.closed_loop_fsr_noise_scale,
            args.closed_loop_gripper_serial,
        ),
        robustness=args.robustness,
        train_also=args.train_also,
        confidence=args.confidence,
        budget=args.budget,
        seed=args.seed,
        workers=args.workers,
        scheduler=args.scheduler,
    )
    for r in rec["results"]:
        print(
            f"{r['mode']:12s} {r['policy']:20s} member {r['correct_member_pct']:5.1f} % "
            f"pair {r['correct_pair_pct']:5.1f} % grasps mean {r['mean_grasps']:.2f} "
            f"median {r['median_grasps']:.0f} max {r['max_grasps']}"
        )
    for r in rec.get("robustness", {}).get("results", []):
        print(
            f"robustness {r['condition']:18s} member {r['correct_member_pct']:5.1f} % "
            f"pair {r['correct_pair_pct']:5.1f} % grasps mean {r['mean_grasps']:.2f} "
            f"max {r['max_grasps']} confident wrong {r['confident_wrong_pct']:.1f} % "
            f"unknown {r['unknown_pct']:.1f} %"
        )
    print(write_recognition_report(rec, args.out_dir))
    return 0
