"""`heli2dof ssp FILE.ssp`: run any flat SSP of FMI 2.0 Co-Simulation FMUs with a fixed-step master.

The SSD is read with fmpy's reader; the connections are resolved here by name (each input from
the one connection that ends at it, system inputs held at 0). Two couplings:

- `ordered` (default): at each communication point, the FMUs are evaluated in the order their
  direct feedthrough requires (taken from each model description's ModelStructure: an output that
  depends on an input must be read after that input is set), then all are stepped. This is what
  OMSimulator's fixed-step master does, and what the scenarios' master does: for our SSP its
  results equal the scenario CSVs bit for bit.
- `jacobi`: every FMU is stepped with the values its inputs had after the previous step, all
  connectors starting at 0, rows recorded after the step (fmpy's `simulate_ssp`, reproduced to
  explain its results: the plant sees each measurement one step late).
- `simultaneous`: after initialisation and after every step, every output is read first and
  every input set after (no FMU sees another's new output within one exchange), rows recorded
  after each exchange, from t = 0: the Ecos engine's fixed-step master (measured: its CSV equals
  ours to its 6 decimals). With the controller's direct feedthrough, two steps lie between a
  measurement and the voltage it causes.

Parameter sets are taken by name from the SSP's `resources/<name>.ssv`, or from the sets bound
on its components (HeliClosedLoop_ecos.ssp), the way Ecos takes them."""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from fmpy import extract
from fmpy.ssp.ssd import find_components, read_ssd, read_ssv

from .cosim import time_grid
from ..fmi.errors import FmuError
from ..fmi.fmi2 import Slave
from ..cmdline.output import write_csv
from ..spec.validate import UsageError, check_archive, check_fmu, check_run, check_writable_file, nearest

COUPLINGS = ("ordered", "jacobi", "simultaneous")


@dataclass
class Node:
    name: str
    slave: Slave
    inputs: list[str]
    outputs: list[str]
    feedthrough: set[str] = field(default_factory=set)  # inputs some output depends on


def check_ssp(ssp: Path) -> None:
    """The SSP as an archive, and each FMU it holds as one, before any work: a broken file is one
    line naming it and its broken part."""
    import tempfile

    check_archive("", ssp, "SSP", "SystemStructure.ssd")
    with zipfile.ZipFile(ssp) as z:
        inner = [n for n in z.namelist() if n.endswith(".fmu")]
        with tempfile.TemporaryDirectory() as d:
            for n in inner:
                p = Path(d) / Path(n).name
                p.write_bytes(z.read(n))
                check_fmu("", p, f"{ssp}: {n}")


def default_stop_time(ssp: Path) -> float:
    """The SSD's DefaultExperiment stopTime (fmpy's reader drops it), or 1 s."""
    import xml.etree.ElementTree as ET

    with zipfile.ZipFile(ssp) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    exp = root.find("{http://ssp-standard.org/SSP1/SystemStructureDescription}DefaultExperiment")
    text = exp.get("stopTime") if exp is not None else None
    return float(text) if text else 1.0


def _typed(kind: str, text: Any) -> Any:
    """An SSV value (fmpy reads them as text) as the FMI type it sets."""
    if kind == "Real":
        return float(text)
    if kind in ("Integer", "Enumeration"):
        return int(text)
    if kind == "Boolean":
        return str(text).lower() in ("true", "1")
    return text


def topological(nodes: dict[str, Node], sources: dict[tuple[str, str], tuple[str | None, str]]) -> list[str]:
    """Evaluation order: a node after every node feeding one of its feedthrough inputs."""
    after: dict[str, set[str]] = {n: set() for n in nodes}
    for (comp, inp), (src, _) in sources.items():
        if src is not None and inp in nodes[comp].feedthrough and src != comp:
            after[comp].add(src)
    order: list[str] = []
    while len(order) < len(nodes):
        ready = [n for n in nodes if n not in order and after[n] <= set(order)]
        if not ready:
            raise UsageError("the SSP has an algebraic loop (direct feedthrough around a cycle); a fixed-step master cannot order it")
        order.append(ready[0])
    return order


def run(ssp: Path, parameter_set: str | None, stop: float | None, step: float | None, coupling: str) -> dict[str, np.ndarray]:
    """The recorded connectors: `component.connector` columns and `time`."""
    ssd = read_ssd(str(ssp))
    system = ssd.system
    stop = stop if stop is not None else default_stop_time(ssp)
    step = step if step is not None else 1e-3
    check_run("", step, stop)
    params: dict[str, Any] = {}
    if parameter_set is not None:
        with zipfile.ZipFile(ssp) as z:
            files = sorted(n[len("resources/"):-len(".ssv")] for n in z.namelist() if n.startswith("resources/") and n.endswith(".ssv"))
        bound = {(c.name, ps.name): ps for c in find_components(system) for b in c.parameterBindings
                 for ps in b.parameterValues if ps.name}
        sets = sorted(set(files) | {name for _, name in bound})
        if parameter_set not in sets:
            raise UsageError(f"--parameter-set {parameter_set!r}: not in {ssp.name}{nearest(parameter_set, sets)}; "
                             f"available: {', '.join(sets)}")
        if parameter_set in files:
            for p in read_ssv(str(ssp), resource=f"resources/{parameter_set}.ssv").parameters:
                params[p.name] = _typed(p.type, p.value)
        for (comp, name), ps in bound.items():
            if name == parameter_set:
                params.update({f"{comp}.{p.name}": _typed(p.type, p.value) for p in ps.parameters})
    unzipped = extract(str(ssp))
    nodes: dict[str, Node] = {}
    try:
        for comp in find_components(system):
            s = Slave(Path(unzipped) / comp.source, comp.name)
            md = s.md
            ins = [c.name for c in comp.connectors if c.kind == "input"]
            outs = [c.name for c in comp.connectors if c.kind == "output"]
            ft = {d.name for o in md.outputs for d in (o.dependencies or []) if d.causality == "input"}
            nodes[comp.name] = Node(comp.name, s, ins, outs, ft)
        sources: dict[tuple[str, str], tuple[str | None, str]] = {}
        for c in system.connections:
            sources[(c.endElement, c.endConnector)] = (c.startElement, c.startConnector)
        for n in nodes.values():
            for i in n.inputs:
                if (n.name, i) not in sources:
                    raise UsageError(f"{ssp.name}: input {n.name}.{i} has no connection; give every input a source")
        order = topological(nodes, sources)
        t = time_grid(0.0, stop, step)
        for n in nodes.values():
            n.slave.instantiate()
            # fmpy's master declares no stop time (and may step past it); ours does.
            n.slave.setup(0.0, None if coupling == "jacobi" else stop)
            n.slave.enter_init()
            own = {k.split(".", 1)[1]: v for k, v in params.items() if k.split(".", 1)[0] == n.name}
            n.slave.set(own)
            n.slave.exit_init()
        return _loop(nodes, order, sources, t, coupling)
    finally:
        for n in nodes.values():
            n.slave.close()
        shutil.rmtree(unzipped, ignore_errors=True)


def _loop(nodes: dict[str, Node], order: list[str], sources: dict[tuple[str, str], tuple[str | None, str]],
          t: np.ndarray, coupling: str) -> dict[str, np.ndarray]:
    names = [f"{n}.{c}" for n in order for c in nodes[n].inputs + nodes[n].outputs]
    rows = np.zeros((len(t), len(names)))
    value: dict[tuple[str | None, str], float] = {}
    vrs = {n: (nodes[n].slave.vrs(nodes[n].inputs), nodes[n].slave.vrs(nodes[n].outputs)) for n in order}
    # Each node's inputs and outputs as prepared calls (the same FMI calls, arrays made once).
    put = {n: nodes[n].slave.real_writer(vrs[n][0]) for n in order}
    get = {n: nodes[n].slave.reader("Real", vrs[n][1]) for n in order}

    def inputs_of(n: str) -> list[float]:
        return [value.get(sources[(n, i)], 0.0) for i in nodes[n].inputs]

    def record(k: int) -> None:
        rows[k] = [v for n in order for v in (inputs_of(n) + [value.get((n, o), 0.0) for o in nodes[n].outputs])]

    if coupling == "ordered":
        for k in range(len(t)):
            for n in order:
                s = nodes[n].slave
                s.time = float(t[k])
                put[n](inputs_of(n))
                for o, x in zip(nodes[n].outputs, get[n]()):
                    value[(n, o)] = x
            # Inputs without feedthrough (the plant's voltages) get their final values only now,
            # once every output of this point is known.
            for n in order:
                put[n](inputs_of(n))
            record(k)
            if k + 1 < len(t):
                for n in order:
                    nodes[n].slave.do_step(float(t[k]), float(t[k + 1] - t[k]))
        times = t
    elif coupling == "simultaneous":
        def exchange() -> None:
            for n in order:
                for o, x in zip(nodes[n].outputs, get[n]()):
                    value[(n, o)] = x
            for n in order:
                put[n](inputs_of(n))

        def sample(k: int) -> None:
            # A row holds the outputs as they are after the exchange: an output that depends on
            # an input (the controller's voltages) already answers the new input, as Ecos records it.
            rows[k] = [v for n in order for v in inputs_of(n) + list(get[n]())]

        exchange()
        sample(0)
        for k in range(len(t) - 1):
            for n in order:
                nodes[n].slave.time = float(t[k])
                nodes[n].slave.do_step(float(t[k]), float(t[k + 1] - t[k]))
            exchange()
            sample(k + 1)
        times = t
    else:
        # fmpy's loop, to the letter: time accumulated step by step while below the stop time
        # (so the last step may end past it), each row labelled with the time before its step.
        h = float(t[1] - t[0]) if len(t) > 1 else 0.0
        stop = float(t[-1])
        labels: list[float] = []
        time = 0.0
        while time < stop and h > 0:
            held = {n: inputs_of(n) for n in order}
            for n in order:
                s = nodes[n].slave
                s.time = time
                put[n](held[n])
                s.do_step(time, h)
                for o, x in zip(nodes[n].outputs, get[n]()):
                    value[(n, o)] = x
            if len(labels) == len(rows):
                rows = np.vstack([rows, np.zeros((len(t), rows.shape[1]))])
            record(len(labels))
            labels.append(time)
            time += h
        times = np.array(labels)
        rows = rows[: len(labels)]
    cols = {"time": times}
    cols.update({name: rows[:, i] for i, name in enumerate(names)})
    return cols


def main(argv: list[str] | None = None, prog: str = "heli2dof ssp") -> int:
    from ..cmdline.args import OneLineParser, glue_values, number

    p = OneLineParser(prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("ssp", type=Path, help="the .ssp file (e.g. results/HeliClosedLoop.ssp)")
    p.add_argument("--parameter-set", help="name of a resources/<name>.ssv in the SSP (e.g. S4, S4_smc); default: none")
    p.add_argument("--stop-time", type=number, help="stop time [s] (default: the SSP's DefaultExperiment)")
    p.add_argument("--step", type=number, help="communication step [s] (default 1e-3)")
    p.add_argument("--coupling", choices=COUPLINGS, default="ordered", help="ordered (default; OMSimulator's), jacobi (fmpy's) or simultaneous (Ecos's)")
    p.add_argument("--out", type=Path, required=True, help="CSV file to write")
    args = p.parse_args(glue_values(list(sys.argv[1:] if argv is None else argv)))
    from ..cmdline.signals import INTERRUPTED, terminate_as_interrupt

    tmp = args.out.with_name(f".{args.out.name}.{os.getpid()}.tmp")
    try:
        with terminate_as_interrupt():
            check_ssp(args.ssp)
            check_writable_file("--out", args.out)
            cols = run(args.ssp, args.parameter_set, args.stop_time, args.step, args.coupling)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            try:
                write_csv(tmp, cols, list(cols))
                tmp.replace(args.out)
            finally:
                tmp.unlink(missing_ok=True)
    except UsageError as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return 2
    except FmuError as e:
        print(f"{prog}: {e}; nothing was written", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"\n{prog}: interrupted; nothing was written to {args.out}. Run the same command again to start over.",
              file=sys.stderr)
        return INTERRUPTED
    print(f"wrote {len(cols['time'])} rows x {len(cols) - 1} signals to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(prog="heli2dof.masters.sspmaster"))
