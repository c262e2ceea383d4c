"""Free loopback ports for tests that start servers (each test picks its own).

The same functions the reliability campaign uses (:mod:`simhost.ports`)."""

from __future__ import annotations

from simhost.ports import free_base_port, free_port

__all__ = ["free_base_port", "free_port"]
