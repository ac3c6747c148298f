"""The simulated bus: cables with byte-accurate timing, latency and seeded faults.

See :mod:`sim.bus.bus` for what it models and what it does not. Typical use by a
virtual array (inside the running loop; every end is a ``firmware_proto`` Link)::

    bus = SimBus(seed=3)
    host, usb = bus.usb("host", "t(0,0)")                      # 125 µs each way
    e, w = bus.cable("t(0,0)", "t(0,1)", a_port="E", b_port="W",
                     baud=1_000_000, faults=FaultModel(byte_corrupt_rate=1e-4))
    bus.cut("t(0,0)", "t(0,1)"); bus.restore("t(0,0)", "t(0,1)")
    bus.kill("t(0,1)"); bus.restart("t(0,1)")                 # same Link objects revive
    bus.counters().bytes_corrupted                              # what was injected
"""

from sim.bus.bus import UART_LATENCY, USB_LATENCY, Cable, SimBus
from sim.bus.faults import FaultCounters, FaultModel
from sim.bus.link import EndDead, SimLink
from sim.bus.wire import TraceEvent

__all__ = [
    "UART_LATENCY",
    "USB_LATENCY",
    "Cable",
    "EndDead",
    "FaultCounters",
    "FaultModel",
    "SimBus",
    "SimLink",
    "TraceEvent",
]
