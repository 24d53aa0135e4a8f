"""HeliClosedLoop.ssp: both FMUs, their connections, parameter sets for the four scenarios and a
default experiment, with the org.openmodelica annotation that makes OMSimulator pick its
fixed-step master (it refuses an SSP without one)."""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

from .cosim import CONTROLLER_ID, MEASURED, PLANT_ID
from .fmu import Slave

NS = (
    'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
    'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
    'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
    'xmlns:oms="https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"'
)
CONNECTIONS = [("plant", n, "controller", n) for n in MEASURED] + [("controller", n, "plant", n) for n in ("Vp", "Vy")]


def _connectors(slave: Slave) -> str:
    out = []
    for v in slave.md.modelVariables:
        if v.causality in ("input", "output"):
            out.append(f'<ssd:Connector name={quoteattr(v.name)} kind="{v.causality}"><ssc:Real unit={quoteattr(v.unit or "1")}/></ssd:Connector>')
    return "\n          ".join(out)


def parameter_set(name: str, values: dict[str, float]) -> str:
    params = "\n    ".join(
        f'<ssv:Parameter name={quoteattr(k)}><ssv:Real value="{v!r}"/></ssv:Parameter>' for k, v in values.items()
    )
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<ssv:ParameterSet {NS} version="1.0" name={quoteattr(name)}>\n'
            f"  <ssv:Parameters>\n    {params}\n  </ssv:Parameters>\n</ssv:ParameterSet>\n")


def ssd(plant: Slave, ctrl: Slave, step: float, stop: float) -> str:
    conns = "\n      ".join(
        f'<ssd:Connection startElement="{a}" startConnector="{b}" endElement="{c}" endConnector="{d}"/>' for a, b, c, d in CONNECTIONS
    )
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription {NS} version="1.0" name="HeliClosedLoop">
  <ssd:System name="HeliClosedLoop" description="2-DOF helicopter plant under SRASMC (eq. 11), paper scenario parameter sets in resources/">
    <ssd:ParameterBindings>
      <ssd:ParameterBinding source="resources/S1.ssv"/>
    </ssd:ParameterBindings>
    <ssd:Elements>
      <ssd:Component name="plant" type="application/x-fmu-sharedlibrary" source="resources/{PLANT_ID}.fmu">
        <ssd:Connectors>
          {_connectors(plant)}
        </ssd:Connectors>
      </ssd:Component>
      <ssd:Component name="controller" type="application/x-fmu-sharedlibrary" source="resources/{CONTROLLER_ID}.fmu">
        <ssd:Connectors>
          {_connectors(ctrl)}
        </ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      {conns}
    </ssd:Connections>
    <ssd:Annotations>
      <ssc:Annotation type="org.openmodelica">
        <oms:Annotations>
          <oms:SimulationInformation>
            <oms:FixedStepMaster description="oms-ma" stepSize="{step!r}" absoluteTolerance="1e-10" relativeTolerance="1e-10"/>
          </oms:SimulationInformation>
        </oms:Annotations>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="{stop!r}">
    <ssd:Annotations>
      <ssc:Annotation type="org.openmodelica">
        <oms:Annotations>
          <oms:SimulationInformation resultFile="HeliClosedLoop_res.mat" loggingInterval="0" bufferSize="10"/>
        </oms:Annotations>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""


def scenario_parameters(plant: Slave, spec_plant: dict[str, Any], spec_scale: dict[str, float]) -> dict[str, float]:
    values = {f"plant.{k}": plant.start_value(k) * f for k, f in spec_scale.items()}
    values.update({f"plant.{k}": float(v) for k, v in spec_plant.items()})
    return values


def build(fmu_dir: Path, out: Path, scenarios: dict[str, tuple[dict[str, Any], dict[str, float]]], step: float, stop: float) -> None:
    """`scenarios` maps a name to (plant values, plant scale factors); each becomes resources/<name>.ssv."""
    with Slave(fmu_dir / f"{PLANT_ID}.fmu", "plant") as plant, Slave(fmu_dir / f"{CONTROLLER_ID}.fmu", "controller") as ctrl:
        text = ssd(plant, ctrl, step, stop)
        sets = {name: parameter_set(name, scenario_parameters(plant, p, s)) for name, (p, s) in scenarios.items()}
    tmp = out.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr(zipfile.ZipInfo("SystemStructure.ssd", (1980, 1, 1, 0, 0, 0)), text)
        for fmu in (PLANT_ID, CONTROLLER_ID):
            z.writestr(zipfile.ZipInfo(f"resources/{fmu}.fmu", (1980, 1, 1, 0, 0, 0)), (fmu_dir / f"{fmu}.fmu").read_bytes())
        for name, body in sorted(sets.items()):
            z.writestr(zipfile.ZipInfo(f"resources/{name}.ssv", (1980, 1, 1, 0, 0, 0)), body)
    tmp.replace(out)


def scenario_parameters_plain(fmu_dir: Path, spec: Any) -> dict[str, float]:
    """The plant values a run used, without the `plant.` prefix (for the cross-check ReadMe)."""
    with Slave(fmu_dir / f"{PLANT_ID}.fmu", "plant") as plant:
        values = scenario_parameters(plant, spec.plant, spec.plant_scale)
    return {k.removeprefix("plant."): v for k, v in values.items()}
