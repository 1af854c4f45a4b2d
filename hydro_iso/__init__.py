"""hydro_iso: emulation of an electro-hydraulic active vibration isolator (Wabner et al., HSM2014).

Layers (imports point downwards only):
  cli/       command line: argument parsing and printing
  nodes/     rclpy edge: thin ROS 2 nodes
  bag/       rosbag2/MCAP edge: writer, reader, recovery, player core
  analysis/  isolation, transmissibility, spectra, plots (arrays in, arrays out)
  core/      pure numpy/scipy physics, ground motion, sensors, control, offline loop
  testing/   plant-contract checker for any plant or hardware driver
"""

import os as _os

__version__ = "0.1.0"

# BLAS single-threaded in every hydro_iso process (set before numpy is imported; a value the
# environment already has is kept).  The matrices here are tiny, and a BLAS thread pool does harm:
# a loop node switches itself to SCHED_FIFO and pins itself to a CPU after numpy has started the
# pool, so the pool's workers (normal scheduling, on the same CPU) cannot run while the node's
# FIFO thread waits for them.  The plant's two matrix exponentials at configure took 1.8-2.0 s of
# CPU that way, at FIFO 30 on the plant's CPU (0.18 s without the pool), until the kernel's fair
# server stopped every real-time thread on that CPU for 50 ms to let a worker run (docs/
# realtime.md, "Timing").  Offline the pool doubled ``tune``'s CPU for nothing.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")
