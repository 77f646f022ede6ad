"""The ``sonofem`` command line.

User errors (bad scene, bad option, existing output folder) print one line on
stderr and exit with status 2, without a traceback. Under ``mpirun`` the solve is
parallel and rank 0 alone builds and writes the images.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from phantoms import SceneError, load_scene
from sonofem.cliargs import DeprecatedForce

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
"""Status of a command stopped by Ctrl-C (128 + SIGINT, as a shell reports it)."""


class Progress:
    """Stage messages on stderr (silenced by ``--quiet``), only on MPI rank 0."""

    def __init__(self, quiet: bool, rank: int = 0):
        self.quiet = quiet or rank != 0
        self.t0 = time.perf_counter()

    def __call__(self, message: str) -> None:
        """Print ``message`` with the elapsed time, unless quiet."""
        if not self.quiet:
            dt = time.perf_counter() - self.t0
            print(f"[sonofem {dt:6.1f} s] {message}", file=sys.stderr, flush=True)


def _rank() -> tuple[object | None, int]:
    if "mpi4py" not in sys.modules and "OMPI_COMM_WORLD_SIZE" not in __import__("os").environ:
        return None, 0
    from mpi4py import MPI

    return MPI.COMM_WORLD, MPI.COMM_WORLD.rank


def _scene(args):
    scene = load_scene(args.scene, lenient=getattr(args, "lenient", False))
    preset = getattr(args, "preset", None)
    if preset:
        scene = dataclasses.replace(scene, fem=dataclasses.replace(scene.fem, preset=preset))
    model = getattr(args, "model", None)
    if model:
        scene = dataclasses.replace(scene, fem=dataclasses.replace(scene.fem, model=model))
    return scene


def _cmd_validate(args) -> int:
    from phantoms import preflight
    from phantoms.summary import summary

    scene = load_scene(args.scene, lenient=args.lenient)
    print(summary(scene))
    # what run would refuse (pose, footprint, depth, size), without mesh or solve
    size = preflight.check(scene, allow_large=args.allow_large)
    _depth_warnings(scene)
    print(f"size       {size.text()}")
    if args.path:  # what sweep --path would refuse before its mesh (plan, precompute memory)
        from sonofem import realtime
        from sonofem.preflight import path_lines

        depth = _path_depth(scene, args, parse_depths(args.depths))
        print("\n".join(path_lines(scene, realtime.parse_path(args.path), depth)))
    else:
        from fem.plan import make_plan  # the one model decision (no dolfinx, no mesh)
        from sonofem.preflight import model_lines

        plan = make_plan(scene)
        print("\n".join(plan.lines() + model_lines(scene, plan)))  # sizes refused as run does
    print("scene is valid")
    if args.view:
        from sonofem.io.view import render_scene

        print(f"view       {render_scene(scene, args.view)}")
    return 0


def _cmd_run(args) -> int:
    from phantoms import preflight
    from sonofem import pipeline
    from sonofem.io import frame as frame_io
    from sonofem.io.output import shared_staged_directory

    scene = _scene(args)
    comm, rank = _rank()
    progress = Progress(args.quiet, rank)
    _refuse_existing(args.output, args.overwrite)
    size = preflight.check(scene, deform=scene.deforms and not (
        args.no_deform and scene.indentation_mm is not None), allow_large=args.allow_large)
    if not args.no_deform and rank == 0:
        _depth_warnings(scene)
    deformation = None
    # --no-deform of a Force scene still solves once: the depth follows from the force
    if scene.deforms and (not args.no_deform or scene.indentation_mm is None):
        progress("solving the deformation (FEM)")
        deformation = pipeline.solve_deformation(scene, comm=comm, progress=progress)
        progress(f"deformation solved: depth {deformation.depth_mm:.3f} mm, "
                 f"force {deformation.reaction_force_n:.4f} N")
    frame = None
    if rank == 0:  # scatterers and image: serial, from the gathered displacement
        progress(f"scatterers and B-mode: {size.text()}")
        frame = pipeline.simulate(scene, deform=not args.no_deform, deformation=deformation)
    xdmf = deformation is not None and not args.no_deform and deformation.depth_mm != 0
    with shared_staged_directory(args.output, force=args.overwrite, comm=comm) as stage:
        if xdmf:  # collective under MPI
            deformation.write_xdmf(stage / "displacement.xdmf")
        if rank == 0:
            frame_io.write_frame_png(frame, stage / "bmode.png")
            frame_io.write_frame_h5(frame, stage / "frame.h5")
    if rank != 0:
        return 0
    out = Path(args.output)
    progress(f"{len(frame.scatterers)} scatterers; stage times "
             + ", ".join(f"{k} {v:.2f} s" for k, v in frame.timings_s.items()))
    print(out / "bmode.png")
    print(out / "frame.h5")
    if xdmf:
        print(out / "displacement.xdmf")
    return 0


def parse_depths(text: str, option: str = "--depths", what: str = "depths in mm") -> list[float]:
    """``"0:4.5:0.5"`` (start:stop:step, stop included) or ``"0,2.5,4.5"`` -> values.

    Depths in mm for ``--depths``; forces in N for ``--forces``.
    """
    try:
        if ":" in text:
            start, stop, step = (float(v) for v in text.split(":"))
            if step <= 0 or stop < start:
                raise ValueError
            n = int(np.floor((stop - start) / step + 1e-9)) + 1
            depths = [round(start + i * step, 12) for i in range(n)]
        else:
            depths = [float(v) for v in text.split(",")]
    except ValueError:
        raise SceneError(
            f"{text!r} is not START:STOP:STEP (step > 0) or a comma list of {what}",
            option,
        ) from None
    if not depths or min(depths) < 0:
        raise SceneError(f"{what} must be >= 0", option)
    return depths


def _cmd_sweep(args) -> int:
    from phantoms import preflight
    from sonofem import pipeline
    from sonofem.io import frame as frame_io
    from sonofem.io.output import staged_directory

    scene = _scene(args)
    depths = parse_depths(args.depths)
    forces = None
    if args.forces is not None:
        if args.path or args.depths_given or args.no_deform:
            raise SceneError("--forces sweeps the probe force: give it without --depths or "
                             "--path", "--forces")
        forces = parse_depths(args.forces, "--forces", "forces in N")
    comm, rank = _rank()
    progress = Progress(args.quiet, rank)
    _refuse_existing(args.output, args.overwrite)
    positions = None
    if forces is not None:
        size = preflight.check(scene, deform=True, depths_mm=[], frames=len(forces),
                               allow_large=args.allow_large)
        progress(f"sweep of {len(forces)} forces from one solve; {size.text()}")
        frames = pipeline.sweep_forces(scene, forces, comm=comm, progress=progress)
        if rank != 0:
            return 0
    elif args.path:
        from sonofem import realtime

        depth = _path_depth(scene, args, depths)
        positions = realtime.parse_path(args.path)
        size = preflight.check(scene, depths_mm=[depth], frames=len(positions),
                               allow_large=args.allow_large)
        progress(f"probe path of {len(positions)} positions at {depth:g} mm "
                 "(precomputed probe response, cached)")
        from sonofem import realtime_reduced

        response = None  # FEM.Model's rule, auto's at the path's depth (issue 26)
        reduced, note = realtime_reduced.path_model(scene, depth, comm)
        if rank == 0 and note:
            print(f"sonofem: {note}", file=sys.stderr)
        if reduced:
            response = realtime._rank_zero_first(comm, lambda: realtime_reduced.reduced_response(
                scene, positions, max_depth_mm=depth, progress=progress))
        # the response is serial (rank 0 builds it, the others read its cache); the frames
        # are shared among the ranks
        frames = realtime.probe_path_frames(scene, positions, depth, response=response,
                                            comm=comm)
        if rank != 0:
            return 0
    else:
        size = preflight.check(scene, deform=not args.no_deform, depths_mm=depths,
                               frames=len(depths), allow_large=args.allow_large)
        if not args.no_deform and rank == 0:
            _depth_warnings(scene, depths)
        progress(f"sweep of {len(depths)} depths" + ("" if args.no_deform else " from one solve")
                 + f"; {size.text()}")
        frames = pipeline.sweep(scene, depths, deform=not args.no_deform, comm=comm,
                                progress=progress)
        if rank != 0:
            return 0
    lateral = None
    if positions is not None:
        start = np.asarray(scene.zone.position_mm)
        lateral = [(np.asarray(f.zone.position_mm) - start) @ scene.zone.lateral_direction
                   for f in frames]
    with staged_directory(args.output, force=args.overwrite) as stage:
        for i, fr in enumerate(frames):
            frame_io.write_frame_png(fr, stage / f"frame_{i:03d}.png")
            frame_io.write_frame_h5(fr, stage / f"frame_{i:03d}.h5")
        frame_io.write_montage(frames, stage / "montage.png", positions_mm=lateral)
        frame_io.write_gif(frames, stage / "sweep.gif")
        table = "force_path" if positions is not None else "force_depth"
        frame_io.write_force_depth(frames, stage / f"{table}.csv", stage / f"{table}.png",
                                   positions_mm=lateral)
    out = Path(args.output)
    for i in range(len(frames)):
        print(out / f"frame_{i:03d}.png")
    for name in ("montage.png", "sweep.gif", f"{table}.csv", f"{table}.png"):
        print(out / name)
    return 0


def _path_depth(scene, args, depths) -> float:
    if args.depths_given:
        if len(depths) != 1:
            raise SceneError("with --path give one depth (e.g. --depths 2.5)", "--depths")
        return depths[0]
    if scene.indentation_mm is None:
        raise SceneError("a probe path needs a depth: --depths D or the scene's Indentation",
                         "--path")
    return scene.indentation_mm


def _cmd_elastography(args) -> int:
    from phantoms import preflight
    from sonofem import elastography
    from sonofem.io import elastography as elastography_io
    from sonofem.io.output import staged_directory

    scene = _scene(args)
    depths = elastography.check_depths(parse_depths(args.depths))
    comm, rank = _rank()
    progress = Progress(args.quiet, rank)
    _refuse_existing(args.output, args.overwrite)
    size = preflight.check(scene, deform=True, depths_mm=depths, frames=len(depths),
                           allow_large=args.allow_large)
    if rank == 0:
        _depth_warnings(scene, depths)
    progress(f"elastography sequence of {len(depths)} frames ({len(depths) - 1} pairs); "
             f"{size.text()}")
    seq = elastography.simulate_sequence(scene, depths, track=not args.no_track, comm=comm,
                                         progress=progress)
    if rank != 0:
        return 0
    with staged_directory(args.output, force=args.overwrite) as stage:
        paths = elastography_io.write_sequence(seq, stage)
    out = Path(args.output)
    for p in paths:
        print(out / p.name)
    return 0


def _cmd_scatterers(args) -> int:
    from sonofem.scatterers_command import run

    return run(args)


def _cmd_bench(args) -> int:
    from sonofem import bench
    from sonofem.io.output import staged_directory

    scene = _scene(args)
    _refuse_existing(args.output, args.overwrite)
    # written into a staging folder renamed into place, as run and sweep: a failed or
    # interrupted study leaves no half-written folder
    with staged_directory(args.output, force=args.overwrite) as stage:
        text, _ = bench.run(scene, stage, quick=args.quick, repeats=args.repeats)
    print(text, end="")
    print(Path(args.output) / "pareto.png")
    return 0


def _depth_warnings(scene, depths_mm=None) -> None:
    """Print preflight's warning on a deep push (> 40 % of the block height) on stderr."""
    from phantoms import preflight

    for line in preflight.depth_notes(scene, depths_mm):
        print(f"sonofem: warning: {line}", file=sys.stderr)


def _refuse_existing(outdir, overwrite: bool) -> None:
    from sonofem.io.output import check_output_dir

    check_output_dir(outdir, overwrite=overwrite)


_DeprecatedForce = DeprecatedForce  # its former name here


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with all sub-commands."""
    parser = argparse.ArgumentParser(prog="sonofem", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=version_text())
    sub = parser.add_subparsers(dest="command", required=True)

    lenient_help = 'unknown scene keys are warnings, not errors (as "Lenient": true)'
    p = sub.add_parser("validate", help="check a scene file and print a summary")
    p.add_argument("scene", help="scene JSON file")
    p.add_argument("--lenient", action="store_true", help=lenient_help)
    p.add_argument("--allow-large", action="store_true",
                   help="accept frames above the scatterer-count limit (README, Size guard)")
    p.add_argument("--view", metavar="PNG", help="also render the scene in 3D to this PNG")
    p.add_argument("--path", default=None,
                   help="check `sweep --path PATH` too: its plan and the probe response's "
                   "precompute memory (refused as the sweep would)")
    p.add_argument("--depths", default=None, help="the path's depth, mm (as for sweep --path)")
    p.set_defaults(func=_cmd_validate)

    def common(p, output_help):
        p.add_argument("scene", help="scene JSON file")
        p.add_argument("-o", "--output", required=True, help=output_help)
        p.add_argument("--overwrite", action="store_true", help="replace an existing output")
        p.add_argument("--force", action=_DeprecatedForce, nargs="?", default=None,
                       help="deprecated name of --overwrite")
        p.add_argument("--allow-large", action="store_true",
                       help="accept frames above the scatterer-count limit (README, Size guard)")
        p.add_argument("--quiet", action="store_true", help="no progress on stderr")
        p.add_argument("--lenient", action="store_true", help=lenient_help)
        p.add_argument(
            "--preset",
            choices=("fast", "balanced", "accurate"),
            help="override the scene's FEM.Preset",
        )
        p.add_argument(
            "--model",
            choices=("linear", "neo-hookean", "auto"),
            help="override the scene's FEM.Model (neo-hookean: large deformation)",
        )

    p = sub.add_parser("run", help="one B-mode frame: deformation, scatterers, image")
    common(p, "output folder (bmode.png, frame.h5, displacement.xdmf)")
    p.add_argument(
        "--no-deform", action="store_true", help="reference image of the same zone, no deformation"
    )
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("sweep", help="frames at several depths from one solve")
    common(p, "output folder (frames, montage.png, sweep.gif, force_depth.csv)")
    p.add_argument(
        "--no-deform",
        action="store_true",
        help="push the zone into undeformed tissue instead (no solve)",
    )
    p.add_argument(
        "--depths", default=None, help="START:STOP:STEP or comma list, mm (default 0:4.5:0.5)"
    )
    p.add_argument(
        "--forces", default=None,
        help="sweep the probe force instead: START:STOP:STEP or comma list, N (one solve)")
    p.add_argument(
        "--path",
        default=None,
        help="slide the probe: START:STOP:STEP or comma list of lateral offsets (mm) from the "
        "scene's probe position, or 'x z; x z' centres; at one depth",
    )
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("elastography", help="compression sequence with true and tracked "
                       "inter-frame displacement and strain")
    common(p, "output folder (sequence.h5, strain_*.png, sequence.gif)")
    p.add_argument("--depths", required=True,
                   help="START:STOP:STEP or comma list of increasing depths, mm (>= 2 frames)")
    p.add_argument("--no-track", action="store_true",
                   help="truth only: skip the speckle tracker (no pymust needed)")
    p.set_defaults(func=_cmd_elastography)

    from sonofem.scatterers_command import add_arguments as scatterers_arguments

    p = sub.add_parser("scatterers", help="SCUS's job alone: the zone's scatterers to a file")
    scatterers_arguments(p)
    p.set_defaults(func=_cmd_scatterers)

    p = sub.add_parser("bench", help="speed-accuracy table and Pareto plot of the FEM settings")
    p.add_argument("scene", help="scene JSON file (with an Indentation)")
    p.add_argument("-o", "--output", default="bench", help="output folder (pareto.png, bench.md)")
    p.add_argument("--quick", action="store_true", help="short version: fast mesh only")
    p.add_argument("--repeats", type=int, default=1, help="timed repeats per configuration")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.add_argument("--lenient", action="store_true", help=lenient_help)
    p.set_defaults(func=_cmd_bench)

    from sonofem.live.command import add_parser as add_live  # no web import until it runs

    add_live(sub)
    from sonofem.cache_command import add_parser as add_cache

    add_cache(sub)
    return parser


def _with_scene_file(exc, args) -> str:
    """The message, prefixed with the scene file when it names a scene key but no file.

    Checks made after loading (pose, footprint, depth, plan) raise with the field only; the
    parser's own errors already carry the file.
    """
    scene = getattr(args, "scene", None)
    field = getattr(exc, "field", None)
    if (isinstance(exc, SceneError) and exc.source is None and scene and field
            and not field.startswith("-")):
        return f"{scene}: {exc}"
    return str(exc)


def version_text() -> str:
    """``sonofem X.Y.Z (Python A.B.C)``: what ``sonofem --version`` prints (no dolfinx import)."""
    import platform

    from sonofem import __version__

    return f"sonofem {__version__} (Python {platform.python_version()})"


def _report_warnings(caught) -> None:
    if not _is_rank_zero():  # under mpirun: once, by rank 0
        return
    seen = set()
    for w in caught:
        text = str(w.message)
        if text not in seen:
            seen.add(text)
            print(f"sonofem: warning: {text}", file=sys.stderr)


def main(argv=None) -> int:
    """Entry point of the ``sonofem`` console script.

    Without ``argv`` (the console script) an interrupted command ends the process at once
    with status 130 (:data:`EXIT_INTERRUPTED`); with ``argv`` (tests, notebooks) it returns.
    """
    from_console = argv is None
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["--version"]:  # before any parser is built
        print(version_text())
        return 0
    if argv[:1] == ["scatterers"]:  # SCUS's job: none of the other commands' parsers/imports
        from sonofem.scatterers_command import build_parser as scatterers_parser

        args = scatterers_parser().parse_args(argv[1:])
        args.console = from_console  # the process is the command's alone
    else:
        args = build_parser().parse_args(argv)
    if hasattr(args, "depths"):
        args.depths_given = args.depths is not None
        args.depths = args.depths or "0:4.5:0.5"
    watchdog = getattr(args, "command", None) in SOLVING_COMMANDS and _is_rank_zero()
    interrupted = False
    # warnings are collected (dolfinx routes them to logging otherwise) and printed once each
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            if watchdog:  # a Ctrl-C inside one long C call is said at once (one line)
                from phantoms import interrupt

                interrupt.start()
            try:
                status = args.func(args)
            except Exception:
                from phantoms import interrupt

                if interrupt.requested():  # a Ctrl-C that PETSc turned into its own error
                    raise KeyboardInterrupt from None
                raise
        except (SceneError, ValueError) as exc:
            if _is_rank_zero():  # under mpirun every rank meets the same input error
                print(f"sonofem: error: {_with_scene_file(exc, args)}", file=sys.stderr)
            return EXIT_USAGE
        except KeyboardInterrupt:
            from phantoms import interrupt

            interrupt.reset()
            if _is_rank_zero():
                print("sonofem: interrupted; no output was written under a final name",
                      file=sys.stderr)
            interrupted = True
            return EXIT_INTERRUPTED
        finally:
            if watchdog:
                interrupt.stop(wait=not interrupted)
            _report_warnings(caught)
            if interrupted and from_console:
                # the outputs are cleaned up already; PETSc's, MPI's and the interpreter's
                # teardown of a large model took seconds more (measured 2-4 s on a loaded
                # machine): the process ends now
                _flush_and_exit(EXIT_INTERRUPTED)
    if from_console and getattr(args, "exit_at_once", False):
        _flush_and_exit(status)  # the file is written; the interpreter's teardown is skipped
    return status


def _flush_and_exit(status: int) -> None:
    import os

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(status)


SOLVING_COMMANDS = ("run", "sweep", "elastography", "bench")
"""Commands that may spend seconds in one factorisation: they start the Ctrl-C watchdog
(:mod:`phantoms.interrupt`)."""


def _is_rank_zero() -> bool:
    """False on the other ranks of an ``mpirun`` (read from the launcher's environment)."""
    import os

    for key in ("OMPI_COMM_WORLD_RANK", "PMI_RANK", "PMIX_RANK"):
        if key in os.environ:
            return os.environ[key] == "0"
    return True


if __name__ == "__main__":
    sys.exit(main())
