"""JUnit XML of a conformance run (the format CI systems read), standard library only."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from firmware_proto.conformance.runner import Outcome, SuiteResult

__all__ = ["junit_xml", "write_junit"]


def junit_xml(suite: SuiteResult) -> str:
    """One ``<testsuite>`` with a ``<testcase>`` per case; times in loop seconds."""
    counts = suite.counts()
    root = ET.Element(
        "testsuite",
        name="firmware_proto.conformance",
        tests=str(len(suite.results)),
        failures=str(counts[Outcome.FAILED]),
        errors=str(counts[Outcome.ERROR]),
        skipped=str(counts[Outcome.SKIPPED]),
        time=f"{suite.duration_s:.3f}",
    )
    props = ET.SubElement(root, "properties")
    ET.SubElement(props, "property", name="endpoint", value=suite.url)
    ET.SubElement(props, "property", name="virtual_time", value=str(suite.virtual_time).lower())
    if suite.shape is not None:
        ET.SubElement(props, "property", name="shape", value=f"{suite.shape[0]}x{suite.shape[1]}")
    for result in suite.results:
        case = result.case
        element = ET.SubElement(
            root,
            "testcase",
            classname=f"conformance.{case.group}",
            name=case.id,
            time=f"{result.duration_s:.3f}",
        )
        case_props = ET.SubElement(element, "properties")
        ET.SubElement(case_props, "property", name="clause", value=case.clause)
        ET.SubElement(case_props, "property", name="title", value=case.title)
        if result.outcome is Outcome.FAILED:
            ET.SubElement(element, "failure", message=result.message).text = result.message
        elif result.outcome is Outcome.ERROR:
            ET.SubElement(element, "error", message=result.message).text = result.message
        elif result.outcome is Outcome.SKIPPED:
            ET.SubElement(element, "skipped", message=result.message)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def write_junit(suite: SuiteResult, path: str | Path) -> Path:
    """Write :func:`junit_xml` to ``path`` (parent folders created); returns the path."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(junit_xml(suite), encoding="utf-8")
    return target
