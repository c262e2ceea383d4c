"""A serial port (``serial:DEVICE:BAUD``) behind the socket calls :class:`MavlinkLink` uses.

pyserial opens and configures the port (raw, 8N1, no flow control, the baud rate, an exclusive
lock so two companions cannot share one port); reading and writing then go straight to the file
descriptor, so the link's ``poll`` loop serves sockets and serial ports alike. A device that
disappears (a USB adapter unplugged, the other end of a pty closed) makes ``recv`` raise
``OSError`` (EIO / ENODEV) or return ``b""``: the link counts it ``link_lost`` and reopens the
path with back-off until it comes back.
"""

from __future__ import annotations

import contextlib
import errno
import os
import select
import stat

import serial

_WRITE_TIMEOUT_S = 1.0


class SerialOpenError(OSError):
    """The serial device could not be opened; ``device`` and ``baud`` say which."""

    def __init__(self, device: str, baud: int, reason: str, err: int | None = None) -> None:
        super().__init__(err or errno.EIO, f"serial {device} at {baud} baud: {reason}")
        self.device = device
        self.baud = baud
        self.reason = reason


def check_device(device: str) -> str:
    """Why ``device`` cannot be a serial port now (missing, not a character device), or ''."""
    try:
        st = os.stat(device)
    except FileNotFoundError:
        return f"{device}: no such device"
    except OSError as exc:
        return f"{device}: {exc.strerror or exc}"
    if not stat.S_ISCHR(st.st_mode):
        return f"{device}: not a character device (a serial port or pty)"
    return ""


class SerialPort:
    """An open serial port with the socket methods the link calls (``recv``, ``sendall``,
    ``fileno``, ``shutdown``, ``close``, ``settimeout``)."""

    def __init__(self, port: serial.Serial, device: str, baud: int) -> None:
        self._port = port
        self._fd: int = port.fd
        self.device = device
        self.baud = baud

    @classmethod
    def open(cls, device: str, baud: int) -> SerialPort:
        why = check_device(device)
        if why:
            raise SerialOpenError(device, baud, why.split(": ", 1)[1], errno.ENOENT)
        try:
            port = serial.Serial(
                port=None,
                baudrate=baud,
                bytesize=serial.EIGHTBITS,
                parity=serial.PARITY_NONE,
                stopbits=serial.STOPBITS_ONE,
                timeout=0,
                write_timeout=_WRITE_TIMEOUT_S,
                xonxoff=False,
                rtscts=False,
                dsrdtr=False,
                exclusive=True,
            )
            port.port = device
            port.open()
            port.reset_input_buffer()  # what the kernel queued before the open is old
        except (serial.SerialException, ValueError, OSError) as exc:
            err = getattr(exc, "errno", None)
            raise SerialOpenError(device, baud, str(exc), err) from exc
        return cls(port, device, baud)

    def fileno(self) -> int:
        return self._fd

    def settimeout(self, _timeout_s: float | None) -> None:  # the socket API; reads never block
        return None

    def recv(self, n: int) -> bytes | None:
        """Up to ``n`` bytes; None when nothing is there yet (a spurious wake-up), ``b""``
        when the device hung up; OSError (EIO, ENODEV) when it went away."""
        try:
            return os.read(self._fd, n)
        except BlockingIOError:
            return b"" if self._hung_up() else None

    def _hung_up(self) -> bool:
        p = select.poll()
        p.register(self._fd, select.POLLIN)
        return any(ev & (select.POLLHUP | select.POLLERR | select.POLLNVAL) for _, ev in p.poll(0))

    def sendall(self, data: bytes) -> None:
        view = memoryview(data)
        p = select.poll()
        p.register(self._fd, select.POLLOUT)
        while view:
            try:
                n = os.write(self._fd, view)
            except BlockingIOError:
                n = 0
            view = view[n:]
            if view:
                ready = p.poll(int(_WRITE_TIMEOUT_S * 1000))
                if not ready:
                    raise TimeoutError(errno.ETIMEDOUT, f"serial {self.device}: write timed out")
                if any(ev & (select.POLLHUP | select.POLLERR | select.POLLNVAL) for _, ev in ready):
                    raise OSError(errno.EIO, f"serial {self.device}: device hung up")

    def shutdown(self, _how: int) -> None:
        return None

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._port.close()


__all__ = ["SerialOpenError", "SerialPort", "check_device"]
