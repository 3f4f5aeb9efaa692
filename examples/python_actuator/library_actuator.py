#!/usr/bin/env python3
"""A beam simulated in Python, driven by the nanobeam pipeline through the
actuator library's C ABI (libnbeam_actuator.so, loaded with ctypes).

This file is only the hardware: what a reading is and how a command is
applied. The library owns the loop (clock, deadlines, holding a late
command, the safe command, validation, the end marker, the report and
signals), so a driver for a real rig has the same shape: replace read and
write with the rig's input and output. It is examples/c_actuator/beam.c in
Python, and needs only the standard library.

The "hardware" is the Duffing beam of section 7.2 of the paper,
  x1' = x2,  x2' = -k1 x1 - k2 x1^3 - g u + d(t),
integrated with its own RK4, the input limited to [u_min, u_max] by the
actuator itself, as an amplifier would.

Started by the supervisor as  library_actuator.py --scenario FILE --prefix P --run-dir DIR
(configs/python-library-actuator.toml); build the library first with
`cargo build --release -p nbeam-actuator` (or set NBEAM_ACTUATOR_LIB).
"""

import ctypes
import math
import os
import sys
import traceback

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.dont_write_bytecode = True  # no __pycache__ left in the checkout
import nbeam_abi as abi  # noqa: E402  (the generated module, next to this file)


class Beam:
    def __init__(self):
        self.x = [1.0, 5.0]  # deflection and velocity
        self.t = 0.0  # the beam's own time, s
        self.ts = 0.0  # control period, s, from the run's information
        self.substeps = 4  # RK4 steps per period
        self.k1, self.k2, self.g = 97.4, -19.97, -1.09
        self.u_min, self.u_max = -30.0, 10.0

    @staticmethod
    def disturbance(t):
        """The disturbance of section 7: 0.2 sin(0.1 pi t) + 0.3 sin(0.2 sqrt(t + 1))."""
        return 0.2 * math.sin(0.1 * math.pi * t) + 0.3 * math.sin(0.2 * math.sqrt(t + 1.0))

    def derivative(self, x, u, t):
        # Written as beam.c writes it, so both beams round alike.
        x2dot = -self.k1 * x[0] - self.k2 * x[0] * x[0] * x[0] - self.g * u + self.disturbance(t)
        return (x[1], x2dot)

    def rk4_step(self, u, h):
        """One RK4 step of length h with the input held."""
        x, t = self.x, self.t
        a = self.derivative(x, u, t)
        b = self.derivative([x[i] + 0.5 * h * a[i] for i in range(2)], u, t + 0.5 * h)
        c = self.derivative([x[i] + 0.5 * h * b[i] for i in range(2)], u, t + 0.5 * h)
        d = self.derivative([x[i] + h * c[i] for i in range(2)], u, t + h)
        self.x = [x[i] + h / 6.0 * (a[i] + 2.0 * b[i] + 2.0 * c[i] + d[i]) for i in range(2)]
        self.t += h

    # The hardware's calls, as the library makes them.

    def start(self, info):
        self.ts = info.contents.ts

    def read(self, _k, _t, out):
        out.contents.y = self.x[0]
        out.contents.x_measured[0], out.contents.x_measured[1] = self.x

    def write(self, u, applied):
        v = min(max(u, self.u_min), self.u_max)
        for _ in range(self.substeps):
            self.rk4_step(v, self.ts / self.substeps)
        applied[0] = v


def callback(fn_type, body):
    """`body` as a C callback: an exception must not cross into C, so it is
    printed and reported to the library as a failed call (non-zero)."""

    def guarded(_ctx, *args):
        try:
            body(*args)
            return 0
        except BaseException:  # noqa: BLE001  (not even KeyboardInterrupt may reach C)
            traceback.print_exc(file=sys.stderr)
            return 1

    return fn_type(guarded)


def main():
    try:
        lib = abi.load_library()
    except OSError as e:
        print(f"library_actuator: {e}", file=sys.stderr)
        return abi.EXIT_CONFIG
    beam = Beam()
    # Kept in locals for the whole run: a callback whose object dies is freed.
    start = callback(abi.START_FN, beam.start)
    read = callback(abi.READ_FN, beam.read)
    write = callback(abi.WRITE_FN, beam.write)
    hw = abi.Hardware(
        abi_version=abi.ABI_VERSION,
        name=b"Python beam (examples/python_actuator/library_actuator.py)",
        start=start,
        read=read,
        write=write,
    )
    args = [os.fsencode(a) for a in sys.argv]
    argv = (ctypes.c_char_p * (len(args) + 1))(*args, None)
    return lib.nbeam_actuator_run(len(args), argv, ctypes.byref(hw), None)


if __name__ == "__main__":
    sys.exit(main())
