#!/usr/bin/env python3
"""`clpsweep run` on a terminal, as a person meets it: the progress bar
redrawn in place, and Ctrl-C, which says what is kept and how to go on.

The program runs on a pseudo-terminal (Python's pty, the same kernel device
tmux and script give it), and Ctrl-C is the byte 0x03 typed into it, which
the terminal's line discipline turns into SIGINT for the foreground process.

Usage: terminal_test.py PATH/TO/clpsweep
"""

import json
import os
import pty
import re
import select
import shutil
import sys
import tempfile
import time

CLPSWEEP = os.path.abspath(sys.argv[1])


def spawn(args, cols=100):
    """The program on a new pseudo-terminal of `cols` columns: (pid, fd)."""
    pid, fd = pty.fork()
    if pid == 0:
        os.execv(CLPSWEEP, [CLPSWEEP] + args)
    import fcntl
    import struct
    import termios
    fcntl.ioctl(fd, termios.TIOCSWINSZ, struct.pack("HHHH", 40, cols, 0, 0))
    return pid, fd


def read_until(fd, pattern, timeout, seen=b""):
    """Reads the terminal until `pattern` (bytes regex) matches what it
    showed, or the program ends, or `timeout` s pass; all it showed."""
    deadline = time.monotonic() + timeout
    while not re.search(pattern, seen):
        left = deadline - time.monotonic()
        if left <= 0:
            break
        ready, _, _ = select.select([fd], [], [], left)
        if not ready:
            break
        try:
            chunk = os.read(fd, 65536)
        except OSError:  # the program ended: EIO on Linux
            break
        if not chunk:
            break
        seen += chunk
    return seen


def finish(pid, fd, seen, timeout=60):
    seen = read_until(fd, rb"(?!)", timeout, seen)  # to the end
    _, status = os.waitpid(pid, 0)
    os.close(fd)
    return os.waitstatus_to_exitcode(status), seen


def sweep(path, radii, cycles):
    with open(path, "w") as f:
        json.dump({"name": "tty", "robots": [3], "r": radii, "rho": 0.1, "cycles": cycles,
                   "transient_cycles": 2, "analyses": ["DIMENSIONS"], "points_per_job": 1}, f)


def test_the_bar_is_redrawn_in_place(tmp):
    spec = os.path.join(tmp, "bar.json")
    sweep(spec, [0.5 + 0.1 * i for i in range(12)], 150)
    pid, fd = spawn(["run", spec, "--out", os.path.join(tmp, "bar"), "--threads", "1"], cols=100)
    code, seen = finish(pid, fd, b"", timeout=120)
    # The terminal writes each newline as "\r\n" (onlcr); the program's own
    # "\r"s are the bar's.
    text = seen.decode().replace("\r\n", "\n")
    assert code == 0, text
    # The bar between the first line and the summary: redrawn with "\r", each
    # drawing cleared to the end of the line, never a new line per update.
    first, rest = text.split("\n", 1)
    assert "12 points (0 cached)" in first, first
    bar, summary = rest.split("\n", 1)
    drawings = bar.split("\r")[1:]
    assert len(drawings) >= 3, repr(bar)
    for drawing in drawings:
        assert drawing.endswith("\x1b[K"), repr(drawing)
        visible = drawing[:-3]
        assert len(visible) < 100, repr(visible)  # within the terminal: no wrap
        assert re.match(r"\[[#.]{10,30}\] \d+/12 OK \d+", visible), repr(visible)
    assert re.search(r"\d+\.\d/s ETA \d+s", bar), repr(bar)  # a rate and a time left
    assert re.match(r"\[#+\] 12/12 OK 12  \d+\.\d/s in \d+\.\ds  DONE$", drawings[-1][:-3]), \
        repr(drawings[-1])
    assert "12 points done (12 OK, 0 SINGULAR, 0 DIVERGED, 0 FAILED)" in summary, summary
    print("ok: the bar is redrawn in place")


def test_ctrl_c_says_what_is_kept_and_rerunning_resumes(tmp):
    spec = os.path.join(tmp, "long.json")
    sweep(spec, [0.5 + 0.05 * i for i in range(40)], 600)
    out = os.path.join(tmp, "long")
    args = ["run", spec, "--out", out, "--threads", "1"]
    pid, fd = spawn(args)
    seen = read_until(fd, rb"\] [1-9]\d*/40 ", 120)  # a point done
    assert re.search(rb"\] [1-9]\d*/40 ", seen), seen
    os.write(fd, b"\x03")  # Ctrl-C
    code, seen = finish(pid, fd, seen)
    text = seen.decode().replace("\r\n", "\n")
    assert code == 130, (code, text)
    m = re.search(r"\nclpsweep: interrupted: (\d+) of 40 points are kept in (\S+); run the same "
                  r"command again to resume \(the points done come from the cache\)", text)
    assert m, repr(text[-400:])
    kept = int(m.group(1))
    assert kept >= 1 and m.group(2) == os.path.join(out, "clpsweep.db"), m.groups()
    # The same command again starts from what was kept.
    pid, fd = spawn(args)
    seen = read_until(fd, rb"points \(\d+ cached\)", 60)
    os.write(fd, b"\x03")
    code, seen = finish(pid, fd, seen)
    m = re.search(rb"40 points \((\d+) cached\)", seen)
    assert m and int(m.group(1)) >= kept, seen
    assert code == 130, code
    print(f"ok: Ctrl-C kept {kept} points, and the rerun took {int(m.group(1))} from the cache")


def main():
    tmp = tempfile.mkdtemp(prefix="clpsweep_terminal_")
    try:
        test_the_bar_is_redrawn_in_place(tmp)
        test_ctrl_c_says_what_is_kept_and_rerunning_resumes(tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
