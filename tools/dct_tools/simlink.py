"""The TCU and the plant in lockstep virtual time, from Python: `dct-sim serve` as a
child process (its line protocol: sim/src/serve.rs), and udsoncan's client over
can-isotp's ISO-TP on that bus.

Why: a diagnostic session written for a real bus (udsoncan over can-isotp, both
third-party and unmodified) then runs against the same Rust cores with no bus, no VM
and no wall clock: virtual time advances only when this side steps it, so a run gives
the same frames and the same answers every time, and a minute of it takes a second.

Everything here is single-threaded and stepped: `SimLink.step` sends what was queued,
advances the cores by one step and hands every frame heard to the listeners; the ISO-TP
layers (`isotp.TransportLayerLogic`, the stack without its own thread) are processed
after each step, and `SimIsoTpConnection.wait_frame` steps until an answer or the
virtual timeout. udsoncan's own overall request timeout still reads the wall clock;
it only bounds a run that hangs.

    db = dct_tools.load_db()
    req, resp = (db.get_message_by_name(n).frame_id for n in ("DIAG_TcuPhysReq", "DIAG_TcuPhysResp"))
    link = SimLink("target/release/dct-sim", ["--clutch-wear", "0.04,0"])
    conn = SimIsoTpConnection(link, isotp.Address(isotp.AddressingMode.Normal_11bits, txid=req, rxid=resp))
    with Client(conn) as client:
        client.change_session(3)
        link.sleep(5.5)  # S3: back in the default session
"""

from __future__ import annotations

import collections
import subprocess
from pathlib import Path
from typing import Any, Callable, Sequence

import can
import isotp
from udsoncan.connections import BaseConnection
from udsoncan.exceptions import TimeoutException

from .candump import CandumpError, Frame, parse_line

#: One lockstep step [s]: the driver's DRV_Inputs cycle, and how often the testers'
#: ISO-TP layers run (their flow control and consecutive frames go out at step ends).
STEP_S = 0.01


class SimError(RuntimeError):
    """`dct-sim serve` refused a line, or ended."""


class SimLink:
    """`dct-sim serve` as a bus in virtual time; a clock (``time``, ``monotonic``,
    ``sleep``) whose seconds are the cores' virtual seconds."""

    def __init__(self, dct_sim: str | Path, args: Sequence[str] = (), step: float = STEP_S,
                 stderr: Any = None) -> None:
        self.step_ms = round(step * 1000)
        if not 1 <= self.step_ms <= 60_000:
            raise ValueError(f"step {step} s is outside 1 ms..60 s")
        self.proc = subprocess.Popen([str(dct_sim), "serve", *args], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=stderr, text=True, bufsize=1)
        self.now = 0.0
        self._listeners: list[Callable[[can.Message], None]] = []
        self._before: list[Callable[[float], None]] = []
        self._after: list[Callable[[], None]] = []

    # The clock of the tests: virtual seconds from the cores' start.
    def time(self) -> float:
        return self.now

    monotonic = time

    def sleep(self, seconds: float) -> None:
        end = self.now + seconds
        while self.now < end - 1e-9:
            self.step()

    def listen(self, fn: Callable[[can.Message], None]) -> None:
        """`fn` gets every frame the TCU and the plant send (stamped in virtual s)."""
        self._listeners.append(fn)

    def before_step(self, fn: Callable[[float], None]) -> None:
        """`fn(now)` runs before each step: a cyclic sender sends here."""
        self._before.append(fn)

    def after_step(self, fn: Callable[[], None]) -> None:
        """`fn()` runs after each step's frames were heard."""
        self._after.append(fn)

    def send(self, msg: can.Message) -> None:
        """`msg` goes on the bus at the current virtual instant (with the next step)."""
        ident = f"{msg.arbitration_id:08X}" if msg.is_extended_id else f"{msg.arbitration_id:03X}"
        self._write(f"(0.000000) sim {ident}#{bytes(msg.data).hex().upper()}\n")

    def step(self) -> None:
        for fn in self._before:
            fn(self.now)
        self._write(f"run {self.step_ms}\n")
        heard = []
        while True:
            line = self._read()
            if line.startswith("at "):
                self.now = float(line[3:])
                break
            try:
                f = parse_line(line)
            except CandumpError as e:
                raise SimError(f"dct-sim serve sent a bad line {line!r}: {e}") from e
            if not isinstance(f, Frame):
                raise SimError(f"dct-sim serve sent {line!r}")
            heard.append(can.Message(timestamp=f.timestamp, arbitration_id=f.arbitration_id, data=f.data,
                                     is_extended_id=f.is_extended, channel="dct-sim"))
        for m in heard:
            for fn in self._listeners:
                fn(m)
        for fn in self._after:
            fn()

    def plant(self, on: bool) -> None:
        """Kills the plant (its state lost) or starts a fresh one, now."""
        self._write("plant on\n" if on else "plant off\n")
        line = self._read()
        if not line.startswith("at "):
            raise SimError(f"dct-sim serve: {line}")

    def close(self, timeout: float = 10) -> int:
        if self.proc.poll() is None:
            try:
                self._write("quit\n")
            except SimError:
                pass
            assert self.proc.stdin is not None
            self.proc.stdin.close()
        return self.proc.wait(timeout)

    def _write(self, text: str) -> None:
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.write(text)
            self.proc.stdin.flush()
        except BrokenPipeError as e:
            raise SimError(f"dct-sim serve ended (status {self.proc.poll()})") from e

    def _read(self) -> str:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            raise SimError(f"dct-sim serve ended (status {self.proc.wait()})")
        if line.startswith("error:"):
            raise SimError(f"dct-sim serve: {line.strip()}")
        return line.rstrip("\n")


class LinkBus:
    """The part of python-can's bus a sender needs (``send``), on a SimLink: for
    ``dct_tools.drive.E2ESender``."""

    def __init__(self, link: SimLink) -> None:
        self.link = link

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.link.send(msg)


class SimIsoTpConnection(BaseConnection):
    """A udsoncan connection on can-isotp's ISO-TP (``isotp.TransportLayerLogic``) over
    a SimLink: waiting for an answer steps virtual time."""

    def __init__(self, link: SimLink, address: isotp.Address, params: dict | None = None,
                 name: str | None = None) -> None:
        super().__init__(name)
        self.link = link
        self._rx: collections.deque[isotp.CanMessage] = collections.deque()
        self.layer = isotp.TransportLayerLogic(rxfn=self._rxfn, txfn=self._txfn, address=address,
                                               params=params)
        self.opened = False
        link.listen(self._heard)
        link.after_step(self._process)

    def _rxfn(self) -> isotp.CanMessage | None:  # no argument: can-isotp calls it non-blocking
        return self._rx.popleft() if self._rx else None

    def _txfn(self, msg: isotp.CanMessage) -> None:
        self.link.send(can.Message(arbitration_id=msg.arbitration_id, data=bytes(msg.data),
                                   is_extended_id=msg.is_extended_id))

    def _heard(self, m: can.Message) -> None:
        if self.opened:
            self._rx.append(isotp.CanMessage(arbitration_id=m.arbitration_id, dlc=m.dlc, data=bytearray(m.data),
                                             extended_id=m.is_extended_id))

    def _process(self) -> None:
        if self.opened:
            self.layer.process()

    def open(self) -> "SimIsoTpConnection":
        self.layer.reset()
        self._rx.clear()
        self.opened = True
        return self

    def __enter__(self) -> "SimIsoTpConnection":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        self.opened = False

    def is_open(self) -> bool:
        return self.opened

    def specific_send(self, payload: bytes, timeout: float | None = None) -> None:
        self.layer.send(bytearray(payload))
        self.layer.process()

    def specific_wait_frame(self, timeout: float | None = None) -> bytes | None:
        end = self.link.now + (2.0 if timeout is None else timeout)
        while not self.layer.available():
            if self.link.now >= end - 1e-9:
                # As udsoncan's own connections: its client tells this from no answer.
                raise TimeoutException(f"no ISO-TP frame within {timeout} s of virtual time")
            self.link.step()
        got = self.layer.recv()
        return None if got is None else bytes(got)

    def empty_rxqueue(self) -> None:
        while self.layer.available():
            self.layer.recv()

    def empty_txqueue(self) -> None:
        self.layer.stop_sending()
