"""Multi-host start-up: JAX's own distributed runtime, from command-line flags.

On one host nothing is needed: training shards each batch over all local devices (CPU cores exposed
with ``XLA_FLAGS=--xla_force_host_platform_device_count=N``, or GPUs). On a cluster, start the same
command on every host with ``--coordinator-address HOST:PORT --num-processes N --process-id I``.
"""

from __future__ import annotations

import argparse

import jax


def add_flags(parser: argparse.ArgumentParser) -> None:
    """Add --coordinator-address, --num-processes and --process-id to an experiment's parser."""
    g = parser.add_argument_group("multi-host (jax.distributed)")
    g.add_argument("--coordinator-address", default=None, help="HOST:PORT of process 0")
    g.add_argument("--num-processes", type=int, default=None, help="number of processes (hosts)")
    g.add_argument("--process-id", type=int, default=None, help="this process's index")


def initialize_from_args(args: argparse.Namespace) -> bool:
    """Call ``jax.distributed.initialize`` when a coordinator is given; True if it was called."""
    addr = getattr(args, "coordinator_address", None)
    if addr is None:
        if getattr(args, "num_processes", None) or getattr(args, "process_id", None) is not None:
            raise ValueError("--num-processes/--process-id: need --coordinator-address as well")
        return False
    if args.num_processes is None or args.process_id is None:
        raise ValueError("--coordinator-address: needs --num-processes and --process-id")
    if not 0 <= args.process_id < args.num_processes:
        raise ValueError(
            f"--process-id: expected 0 <= id < {args.num_processes}, got {args.process_id}"
        )
    jax.distributed.initialize(addr, args.num_processes, args.process_id)
    return True
