"""The paper's own computations: the mobility of a planar arm, its figures."""

from __future__ import annotations

import argparse
import json

import numpy as np

from .args import (
    UsageError,
    out_dir,
    parse_floats,
)


def cmd_mobility(args: argparse.Namespace) -> int:
    from impctl.reference import mobility

    lengths = parse_floats(args.lengths, "--lengths")
    q = parse_floats(args.q, "--q", len(lengths))
    if any(v <= 0 for v in lengths):
        raise UsageError("--lengths: every link length must be > 0 m")
    if args.density <= 0:
        raise UsageError("--density: must be > 0 kg/m")
    w = mobility.planar_mobility(np.array(lengths), args.density, np.array(q))
    g = mobility.gyration(w)
    result = {
        "W": w.tolist(),
        "eigenvalues": g.eigenvalues.tolist(),
        "eigenvectors": g.eigenvectors.T.tolist(),
    }
    if args.json:
        print(json.dumps(result))
    else:
        print("W (1/kg):")
        for row in w:
            print("  " + "  ".join(f"{v:+.6f}" for v in row))
        for val, vec in zip(g.eigenvalues, g.eigenvectors.T, strict=True):
            mass = 1 / val if val > 0 else float("inf")
            print(f"  λ = {val:.6f} 1/kg (apparent mass {mass:.3f} kg) along {np.round(vec, 4)}")
    return 0


def cmd_figure(args: argparse.Namespace) -> int:
    from impctl.host.reports import figures

    out = out_dir(args.out)
    paths = {1: figures.figure1, 2: figures.figure2}[args.number](out)
    for p in paths:
        print(p)
    return 0


def add_mobility(sub) -> None:
    """The ``mobility`` command's flags."""
    m = sub.add_parser("mobility", help="end-point mobility W = J M⁻¹ Jᵀ of a planar arm of rods",
                       description="End-point mobility W = J M⁻¹ Jᵀ of a planar arm of rods, "
                                   "its eigenvalues (ascending) and eigenvectors. In --json the "
                                   "eigenvectors are rows: row i is the unit eigenvector of "
                                   "eigenvalue i (reference.mobility.gyration holds them as "
                                   "columns).")
    m.add_argument("--lengths", default="1,2,3", help="link lengths, m")
    m.add_argument("--density", type=float, default=1.0, help="linear density, kg/m")
    m.add_argument("--q", required=True, help="relative joint angles, rad")
    m.add_argument("--json", action="store_true")
    m.set_defaults(func=cmd_mobility)


def add_figure(sub) -> None:
    """The ``figure`` command's flags."""
    f = sub.add_parser("figure", help="reproduce one of the paper's figures as PNG")
    f.add_argument("number", type=int, choices=[1, 2])
    f.add_argument("--out", default="out", help="output folder")
    f.set_defaults(func=cmd_figure)
