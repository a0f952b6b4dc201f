"""``lfd``: the project's command line (installed as ``.venv/bin/lfd`` by the set-up).

Each subcommand lives in the package it belongs to; this module only dispatches, importing the
subcommand's module when it is used so that ``lfd --help`` stays fast.
"""
from __future__ import annotations

import argparse
import importlib
import os
import pathlib
import signal
import subprocess
import sys
import threading

# name -> (module with add_arguments(parser) and run(args) -> int, one-line help)
SUBCOMMANDS = {
    "demo": ("lfd_executive.demo", "the main job: learn pick-and-place from the shipped bags, replay it in new configurations, write a report"),
    "learn": ("lfd_executive.learn_cli", "learn a task from bags: segmentation -> frames -> DMPs -> FSA, written as a model directory"),
    "segment": ("lfd_segmentation.cli", "segment demonstrations (bags or .npz) with the BP-AR-HMM"),
    "frames": ("lfd_frames.cli", "detect the coordinate frame of every segment"),
    "fsa": ("lfd_fsa.cli", "build the task FSA (with semantic splitting) and draw it"),
    "record": ("lfd_sim_bridge.record_cli", "record demonstrations with the simulated PR2 and its scripted teacher into bags"),
    "bag": ("lfd_sim_bridge.bag_cli", "inspect, check and repair demonstration bags"),
    "subgoals": ("lfd_segmentation.subgoals.cli", "portable subgoal discovery (thesis Ch. 3): the Light-Chain experiment, IGMM / E-M options"),
    "score": ("lfd_executive.evaluation", "score a model or segmentation: sharing across demonstrations, Hamming distance "
                                          "to the teacher's phases, how the coordinate frames were decided"),
}


def _root() -> pathlib.Path:
    return pathlib.Path(os.environ.get("LFD_ROOT") or pathlib.Path(__file__).resolve().parents[2])


def _run_tests(args: argparse.Namespace) -> int:
    """Run the whole test suite (pytest) from the repository root.

    Interrupted, pytest is given the time to tear its fixtures down (they stop the node processes
    the tests started, which run in sessions of their own): a terminal's Ctrl-C reaches it itself
    (same process group); on SIGTERM it gets a SIGINT; killed only if it has not ended in 60 s.
    (``subprocess.call`` would SIGKILL it 0.25 s after the interrupt, leaving those nodes running.)
    """
    cmd = [sys.executable, "-m", "pytest", *args.pytest_args]
    proc = subprocess.Popen(cmd, cwd=str(_root()))
    try:
        return proc.wait()
    except KeyboardInterrupt as exc:
        if isinstance(exc, Terminated):
            proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        raise


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lfd",
        description="lfd: learning multi-step manipulation tasks from unstructured demonstrations "
                    "(Niekum 2013) on ROS 2 Jazzy.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    t = sub.add_parser("test", help="run the whole test suite (extra arguments go to pytest)")
    t.add_argument("pytest_args", nargs=argparse.REMAINDER, help="arguments for pytest")
    t.set_defaults(func=_run_tests)
    for name, (module, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, add_help=False)
        p.set_defaults(module=module)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM (``kill``, a supervisor, a CI time-out): ends a command the way Ctrl-C does, so every
    clean-up written for Ctrl-C (``finally`` blocks, stopping the graph's node processes) runs."""


def _interrupted(prog: str, exc: KeyboardInterrupt) -> int:
    """The one line and the status of an interrupted command: SIGTERM (:class:`Terminated`) ->
    ``prog: terminated``, 143; Ctrl-C -> ``prog: interrupted``, 130."""
    if isinstance(exc, Terminated):
        print(f"\n{prog}: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    print(f"\n{prog}: interrupted", file=sys.stderr)
    return 130


def _interrupt(exc_type: type[BaseException]) -> None:
    processes = sys.modules.get("lfd_executive.processes")
    if processes is not None and processes.defer_interrupt(exc_type):
        return   # a node process is being started: raised as soon as it is registered (and can be stopped)
    raise exc_type()


def _on_sigterm(signum, frame) -> None:
    # once: a second SIGTERM while cleaning up must not abort the clean-up (which ends by itself:
    # each node gets SIGINT, then SIGKILL after a time-out)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    _interrupt(Terminated)


def _on_sigint(signum, frame) -> None:
    _interrupt(KeyboardInterrupt)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    prog = f"lfd{' ' + argv[0] if argv else ''}"
    processes = sys.modules.get("lfd_executive.processes")
    before = {id(x) for x in processes.live_processes()} if processes else set()   # (a caller's own: not ours to stop)
    in_main_thread = threading.current_thread() is threading.main_thread()   # (signal handlers live there only)
    previous = {}
    if in_main_thread:
        previous = {signal.SIGTERM: signal.signal(signal.SIGTERM, _on_sigterm)}
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:   # (not when SIGINT is ignored)
            previous[signal.SIGINT] = signal.signal(signal.SIGINT, _on_sigint)
    try:
        return _main(argv)
    except KeyboardInterrupt as exc:   # Ctrl-C / SIGTERM while a subcommand is still being imported or parsed
        return _interrupted(prog, exc)
    finally:
        # node processes a command started and did not stop (it was interrupted, or failed while
        # its graph came up) run in sessions of their own: nothing else would ever stop them
        for sig in previous:   # (stop_all ends by itself: SIGINT to each node, SIGKILL after 10 s)
            signal.signal(sig, signal.SIG_IGN)
        processes = sys.modules.get("lfd_executive.processes")
        if processes is not None:
            processes.stop_all(only=lambda x: id(x) not in before)
        for sig, handler in previous.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


def _main(argv: list[str]) -> int:
    parser = build_parser()
    if not argv:
        parser.print_help()
        return 0
    if argv[0] == "test":  # everything after "test" belongs to pytest, options included
        return _run_tests(argparse.Namespace(pytest_args=argv[1:]))
    ns, rest = parser.parse_known_args(argv[:1])
    if getattr(ns, "module", None) is None:
        parser.parse_args(argv)  # prints usage / help and exits
        return 0
    try:
        module = importlib.import_module(ns.module)
    except ModuleNotFoundError as exc:
        if exc.name and ns.module.startswith(exc.name):
            print(f"lfd {argv[0]}: not available yet in this version (module {ns.module} is missing)", file=sys.stderr)
            return 2
        raise
    sub = argparse.ArgumentParser(prog=f"lfd {argv[0]}", description=SUBCOMMANDS[argv[0]][1])
    module.add_arguments(sub)
    args = sub.parse_args(argv[1:])
    return run_command(f"lfd {argv[0]}", module.run, args)


def run_command(prog: str, run, args: argparse.Namespace) -> int:
    """The one rule every subcommand ends by: its own status, or one line and a non-zero status.

    A bad input or an unwritable output (:class:`lfd_data.DataError`, ``OSError``) -> ``prog: ...``
    and status 1; Ctrl-C -> ``prog: interrupted`` and 130; SIGTERM (with :func:`main`'s handler)
    -> ``prog: terminated`` and 143; a closed standard output (``lfd bag info | head``) ends
    quietly with the status of a pipe (141, SIGPIPE). Anything else is a bug and keeps its traceback.
    """
    from lfd_data import DataError

    try:
        return int(run(args) or 0)
    except KeyboardInterrupt as exc:
        return _interrupted(prog, exc)
    except BrokenPipeError:
        try:   # nothing more can be written to stdout; keep Python's exit flush quiet too
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except OSError:
            pass
        return 141
    except DataError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"{prog}: {exc.strerror or exc}{':' + where if where else ''}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
