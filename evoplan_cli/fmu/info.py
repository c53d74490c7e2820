"""`evoplan fmu info`: what an FMU declares (interfaces, platforms, variables), from its modelDescription.xml."""

from __future__ import annotations

from pathlib import Path

import fmpy

from evoplan_cli.fmu.archive import read_description


def fmu_info(path: str | Path) -> dict:
    """Model facts and one entry per variable (name, value reference, type, causality, variability, start, unit)."""
    path = Path(path)
    description = read_description(path)
    interfaces = [
        name
        for name, kind in (("CoSimulation", description.coSimulation), ("ModelExchange", description.modelExchange))
        if kind is not None
    ]
    variables = [
        {
            "name": v.name,
            "value_reference": v.valueReference,
            "type": v.type,
            "causality": v.causality,
            "variability": v.variability,
            "start": v.start,
            "unit": v.unit,
            "description": v.description,
        }
        for v in description.modelVariables
    ]
    return {
        "file": str(path),
        "model_name": description.modelName,
        "fmi_version": description.fmiVersion,
        "guid": description.guid,
        "description": description.description,
        "generation_tool": description.generationTool,
        "interfaces": interfaces,
        "platforms": fmpy.supported_platforms(str(path)),
        "variables": variables,
    }


def fmu_info_text(info: dict) -> str:
    lines = [
        f"{info['file']}: {info['model_name']} (FMI {info['fmi_version']}, {', '.join(info['interfaces']) or 'no interface'})",
        f"  platforms: {', '.join(info['platforms']) or 'none'}",
        f"  {'causality':<10} {'type':<8} {'vr':>4}  {'name':<26} {'start':>12} {'unit':<10} description",
    ]
    for v in info["variables"]:
        lines.append(
            f"  {v['causality']:<10} {v['type']:<8} {v['value_reference']:>4}  {v['name']:<26} "
            f"{v['start'] or '':>12} {v['unit'] or '':<10} {v['description'] or ''}"
        )
    return "\n".join(lines)
