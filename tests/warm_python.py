"""The `python` of a forked Snakemake's jobs (tests/warm_fork.py writes it, behind a line
`#!<the venv's python> -SE`, into a folder of its own): `python -m algorithms.train ...` and
`python SCRIPT.py ...` (Snakemake's `script:` jobs) run as a fork of the test worker's warm
process instead of a fresh interpreter that imports torch or pandas again. Only the standard
library, no site: it starts in a few milliseconds.

It sends its arguments, folder and environment, and its stdin, stdout and stderr, to the job
server named by $WARM_FORK_JOBS; forwards the signals it gets to the job; and ends as the job
ended: its exit code, or killed by the same signal. Any other command line, or no server to
reach, is handed to the real interpreter (exec)."""
import contextlib
import json
import os
import signal
import socket
import struct
import sys

FORWARDED = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP, signal.SIGQUIT, signal.SIGUSR1,
             signal.SIGUSR2)


def forkable(args):
    return args[:2] == ["-m", "algorithms.train"] or (
        bool(args) and args[0].endswith(".py") and not args[0].startswith("-"))


def read_exactly(conn, size):
    data = b""
    while len(data) < size:
        chunk = conn.recv(size - len(data))
        if not chunk:
            sys.exit("warm_python: the job server closed the connection")
        data += chunk
    return data


def open_or_null(fd):
    try:
        os.fstat(fd)
        return fd
    except OSError:
        return os.open(os.devnull, os.O_RDWR)


def main(args):
    address = os.environ.get("WARM_FORK_JOBS")
    if not address or not forkable(args):
        os.execv(sys.executable, [sys.executable, *args])
    # a signal that comes before the job's pid is known is forwarded once it is
    job, pending = [], []

    def forward(number, _frame):
        if job:
            with contextlib.suppress(ProcessLookupError):  # it ended just now
                os.kill(job[0], number)
        else:
            pending.append(number)
    for sig in FORWARDED:
        signal.signal(sig, forward)
    conn = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        conn.connect(address)
    except OSError:  # the server is gone: the real interpreter
        os.execv(sys.executable, [sys.executable, *args])
    request = json.dumps({"args": args, "cwd": os.getcwd(), "env": dict(os.environ)}).encode()
    socket.send_fds(conn, [struct.pack("!Q", len(request))], [open_or_null(fd) for fd in (0, 1, 2)])
    conn.sendall(request)
    job.append(struct.unpack("!i", read_exactly(conn, 4))[0])
    for number in pending:
        with contextlib.suppress(ProcessLookupError):
            os.kill(job[0], number)
    status = struct.unpack("!i", read_exactly(conn, 4))[0]
    if os.WIFSIGNALED(status):
        number = os.WTERMSIG(status)
        signal.signal(number, signal.SIG_DFL)
        os.kill(os.getpid(), number)
        os._exit(128 + number)
    os._exit(os.waitstatus_to_exitcode(status))


if __name__ == "__main__":
    main(sys.argv[1:])
