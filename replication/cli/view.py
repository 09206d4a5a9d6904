"""``replication view``: a Rerun recording of a run's MCAP dataset, opened in the viewer.

Without ``--episodes`` / ``--episode`` it opens the run's default recording ``<run>.rrd``
(rebuilt when missing or older than the .mcap); with them it builds a recording of exactly those
training episodes (and of the evaluations made after them), any episode of the run: what the
dataset stores only as summaries is replayed exactly (:mod:`replication.io.dataset.replay`, with a
progress line on stderr when it takes more than a moment) and marked as replayed. A run with two
eavesdroppers (D35, dataset format version 3) shows both: the second eave in its own colour and
entities (:mod:`replication.io.rerun.scene`).
"""

from __future__ import annotations

import argparse
import errno
import ipaddress
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

from replication.errors import UserError, os_error_text

DEFAULT_MAX_EPISODES = 1000
LOOPBACK = "127.0.0.1"


def register(sub) -> None:
    from replication.io.rerun.recording import DEFAULT_EVERY, DEFAULT_PATHS

    p = sub.add_parser(
        "view", help="open a run's MCAP dataset in the Rerun viewer",
        description="Build a Rerun recording (.rrd) of a run's MCAP dataset and open it: the "
                    "viewer when a display is available, else print how to open it.")
    p.add_argument("mcap", type=Path, metavar="RUN.mcap", help="a run's MCAP dataset")
    sel = p.add_mutually_exclusive_group()
    sel.add_argument("--episodes", type=_episode_range, metavar="A:B",
                     help="training episodes A <= E < B (0-based, like a Python slice; A or B "
                          "may be omitted)")
    sel.add_argument("--episode", type=_episode_number, metavar="N",
                     help="one training episode (0-based)")
    p.add_argument("--every", type=_positive, default=DEFAULT_EVERY, metavar="K",
                   help=f"default recording: show every K-th training episode and evaluation "
                        f"(default {DEFAULT_EVERY})")
    p.add_argument("--paths", type=_positive, default=DEFAULT_PATHS, metavar="P",
                   help=f"eave paths shown per evaluation (default {DEFAULT_PATHS})")
    p.add_argument("--max-episodes", type=_positive, default=DEFAULT_MAX_EPISODES, metavar="N",
                   help=f"refuse selections of more episodes (default {DEFAULT_MAX_EPISODES})")
    p.add_argument("--out", type=Path, metavar="FILE.rrd",
                   help="where to write the recording (default: next to the .mcap)")
    p.add_argument("--rebuild", action="store_true",
                   help="rebuild the default recording even if it is up to date")
    p.add_argument("--no-open", action="store_true", help="only write the recording")
    p.add_argument("--web", action="store_true",
                   help="serve the web viewer at http://127.0.0.1:PORT until interrupted "
                        "(works without a display; open the printed URL in any browser)")
    p.add_argument("--port", type=_port, default=9090, help="web viewer port (default 9090)")
    p.add_argument("--grpc-port", type=_port, default=None,
                   help="gRPC port of the web viewer's data server (default: a free port)")
    p.add_argument("--bind", type=_address, default=LOOPBACK, metavar="ADDRESS",
                   help=f"IP address both servers of --web listen on (default {LOOPBACK}, this "
                        "machine only; they have no authentication, 0.0.0.0 exposes the run to "
                        "the network)")
    p.set_defaults(func=run)


# ----------------------------------------------------------------------------- argument types

def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def _positive(text: str) -> int:
    v = _int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def _port(text: str) -> int:
    v = _int(text)
    if not 1 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"not a TCP port: {v}")
    return v


def _address(text: str) -> str:
    try:
        return str(ipaddress.ip_address(text.strip()))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an IP address: {text!r}") from None


def _episode_number(text: str) -> tuple[int, int]:
    v = _int(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"episode must be >= 0, got {v}")
    return (v, v + 1)


def _episode_range(text: str) -> tuple[int | None, int | None]:
    a, colon, b = text.partition(":")
    if not colon:
        raise argparse.ArgumentTypeError(f"expected A:B, got {text!r}")
    start = _int(a) if a.strip() else None
    stop = _int(b) if b.strip() else None
    if (start is not None and start < 0) or (stop is not None and stop < 0):
        raise argparse.ArgumentTypeError(f"episodes must be >= 0, got {text!r}")
    if start is not None and stop is not None and stop <= start:
        raise argparse.ArgumentTypeError(f"empty range {text!r} (need A < B)")
    return (start, stop)


# ----------------------------------------------------------------------------- command

def resolve_range(spec: tuple[int | None, int | None], total: int, mcap: Path,
                  max_episodes: int) -> tuple[int, int]:

    start = 0 if spec[0] is None else spec[0]
    stop = total if spec[1] is None else spec[1]
    if total == 0:
        raise UserError(f"{mcap}: the run has no episodes")
    if start >= total or stop > total:
        bad = start if start >= total else stop - 1
        raise UserError(f"{mcap}: episode {bad} is out of range (the run has episodes "
                        f"0..{total - 1})")
    if stop <= start:
        raise UserError(f"{mcap}: empty episode range {start}:{stop}")
    if stop - start > max_episodes:
        raise UserError(f"{mcap}: {stop - start} episodes selected, more than --max-episodes "
                        f"{max_episodes}; narrow --episodes or raise --max-episodes")
    return start, stop


def run(args) -> int:

    mcap = args.mcap
    try:
        if not mcap.is_file():
            raise UserError(f"{mcap}: no such file" if not mcap.exists() else
                            f"{mcap}: not a file")
    except OSError as exc:  # a name too long, a path through a file
        raise UserError(f"{mcap}: {exc.strerror or exc}") from None
    try:
        out = build(args)  # DatasetError (one line naming the file) -> exit 2 in cli.main
    except OSError as exc:
        raise UserError(f"cannot write the recording: {os_error_text(exc)}") from None
    return open_recording(out, args)


def build(args) -> Path:
    from replication import data
    from replication.io.rerun import recording

    mcap = args.mcap
    spec = args.episodes or args.episode
    if spec is None:
        out = args.out or recording.default_rrd_path(mcap)
        reuse = (args.out is None and not args.rebuild and args.every == recording.DEFAULT_EVERY
                 and args.paths == recording.DEFAULT_PATHS and out.exists()
                 and out.stat().st_mtime >= mcap.stat().st_mtime)
        if reuse:
            data.load_config(mcap)  # still reject a damaged dataset
            return out
        _check_folder(out)
        stats = recording.write_run_recording(mcap, out, every=args.every, n_paths=args.paths,
                                              progress=True)
    else:
        total = _episode_count(mcap)
        start, stop = resolve_range(spec, total, mcap, args.max_episodes)
        out = args.out or mcap.with_name(f"{mcap.stem}.episodes_{start}-{stop}.rrd")
        _check_folder(out)
        stats = recording.write_episodes_recording(mcap, out, start, stop, n_paths=args.paths,
                                                   progress=True)
    replayed = recording.Replayed(stats.replayed_flights, stats.replayed_evaluations)
    print(f"wrote {out} ({stats.bytes / 1e6:.1f} MB: {_n(stats.episodes, 'episode')}, "
          f"{_n(stats.training_flights, 'training flight')}, "
          f"{_n(stats.evaluations, 'evaluation')}"
          + (f"; {replayed.describe()} exactly from the run's config and seed" if replayed
             else "") + ")")
    return out


def _n(k: int, noun: str) -> str:
    return f"{k} {noun}{'' if k == 1 else 's'}"


def _episode_count(mcap: Path) -> int:
    from replication import data

    df = data.load_episodes(mcap, fields=["episode"])
    return int(df["episode"].max()) + 1 if len(df) else 0


def _check_folder(out: Path) -> None:

    if out.suffix != ".rrd":
        raise UserError(f"--out {out}: the file name must end in .rrd")
    folder = out.parent if str(out.parent) else Path(".")
    if out.exists() and out.is_dir():
        raise UserError(f"--out {out} is a folder")
    if folder.exists() and not os.access(folder, os.W_OK):
        raise UserError(f"cannot write in {folder}; choose another place with --out")


def rerun_executable() -> str:
    exe = Path(sys.executable).with_name("rerun")
    return str(exe) if exe.exists() else (shutil.which("rerun") or "rerun")


def has_display(env=None) -> bool:
    env = os.environ if env is None else env
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def free_port(avoid: int | None = None) -> int:
    """A free TCP port on the loopback other than ``avoid``."""
    while True:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        if port != avoid:
            return port


def web_command(rrd: Path, port: int, grpc_port: int, bind: str = LOOPBACK) -> list[str]:
    """``rerun --serve-web``: the web viewer and its gRPC data server, like ``--web-viewer``
    but without trying to open a browser on this (possibly headless) machine; both listen on
    ``bind`` (rerun's own default is every interface)."""
    return [rerun_executable(), "--serve-web", "--bind", bind, "--web-viewer-port", str(port),
            "--port", str(grpc_port), str(rrd)]


def _host(bind: str) -> str:
    """The host of the printed URL: the bound address, the loopback for a wildcard."""
    addr = ipaddress.ip_address(bind)
    if addr.is_unspecified:
        return LOOPBACK
    return f"[{addr}]" if addr.version == 6 else str(addr)


def web_url(port: int, grpc_port: int, bind: str = LOOPBACK) -> str:
    from urllib.parse import quote

    host = _host(bind)
    return (f"http://{host}:{port}/?url="
            + quote(f"rerun+http://{host}:{grpc_port}/proxy", safe=""))


def check_ports(bind: str, ports: dict[str, int]) -> None:
    """Bind each port on ``bind`` (and let it go) before anything is announced: a port in use,
    a privileged port or an address this machine does not have is one line, exit 2."""
    family = socket.AF_INET6 if ipaddress.ip_address(bind).version == 6 else socket.AF_INET
    for flag, port in ports.items():
        try:
            with socket.socket(family, socket.SOCK_STREAM) as s:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                s.bind((bind, port))
                s.listen()
        except OSError as exc:
            reason = {errno.EADDRINUSE: "is in use", errno.EACCES:
                      "needs privileges (ports below 1024); choose a port above 1023",
                      errno.EADDRNOTAVAIL: "cannot be bound: this machine has no such address"
                      }.get(exc.errno, f"cannot be bound ({exc.strerror or exc})")
            raise UserError(f"{flag} {port} on {bind} {reason}") from None


def open_recording(rrd: Path, args) -> int:
    if args.no_open:
        return 0
    if args.web:
        grpc = args.grpc_port or free_port(avoid=args.port)
        if grpc == args.port:
            raise UserError(f"--grpc-port {grpc} must differ from --port")
        bind = getattr(args, "bind", LOOPBACK)
        check_ports(bind, {"--port": args.port, "--grpc-port": grpc})
        if not ipaddress.ip_address(bind).is_loopback:
            sys.stderr.write(f"replication: warning: --bind {bind}: the viewer and its data "
                             "have no authentication and are open to the network\n")
        print(f"serving the web viewer at {web_url(args.port, grpc, bind)} (Ctrl-C to stop)",
              flush=True)
        try:
            return subprocess.call(web_command(rrd, args.port, grpc, bind))
        except KeyboardInterrupt:
            return 0
    if has_display():
        return subprocess.call([rerun_executable(), str(rrd)])
    exe = rerun_executable()
    print(f"no display (DISPLAY/WAYLAND_DISPLAY unset); open the recording with\n"
          f"  {exe} {rrd}\n"
          f"where there is one, or serve the web viewer at {web_url(9090, 9877)} with\n"
          f"  {' '.join(web_command(rrd, 9090, 9877))}")
    return 0
