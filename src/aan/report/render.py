"""One renderer for every scenario's report: ``aan reproduce`` (a section per variant) and ``aan run --out``
(``report.md`` of the default variant) both write what it gives.

A scenario declares its section as the entry point :attr:`aan.scenarios.Scenario.report`, one function per
paper's room (:mod:`aan.report.cao2021`, :mod:`aan.report.han2023`, :mod:`aan.report.xu2023`); notes several
sections share (:data:`aan.report.notes.SHARED_NOTES`) are stated once, after the first section that links to them.
"""

from __future__ import annotations

from pathlib import Path

from ..scenarios.registry import entry_point
from .notes import SHARED_NOTES


def variant_lines(sc, vlabel: str, results: list, expected: dict, folder: Path, root: Path) -> list[str]:
    """The markdown of one variant of ``sc``: its report section, given ``results`` [(run, result, metrics)] and
    the paper's ``expected`` values; figures are written into ``folder`` and linked relative to ``root``. A
    scenario without a report section gives no lines."""
    if not sc.report:
        return []
    return entry_point(sc.report)(sc, vlabel, results, expected, folder, root)


def shared_note_lines(scenario_id: str, said: set[str]) -> list[str]:
    """The shared notes a section of ``scenario_id`` links to that are not in ``said`` yet (added to it)."""
    lines = []
    for key, (prefix, title, text) in SHARED_NOTES.items():
        if scenario_id.startswith(prefix) and key not in said:
            said.add(key)
            lines += [f'<a id="{key}"></a>', "", *([f"**{title}**", ""] if title else []), text.strip(), ""]
    return lines


def write_run_report(sc, results: dict, folder: Path) -> None:
    """``aan run --out``: ``folder/report.md`` and its figures for ``results`` {run name: (run, result, metrics)}
    of the scenario's default variant, compared with the paper's values of that variant where it has them."""
    expected = sc.expected.get("values", {}).get("default", {})
    lines = variant_lines(sc, "default", list(results.values()), expected, folder, folder)
    lines += shared_note_lines(sc.id, set())
    (folder / "report.md").write_text(f"# {sc.id}\n\n" + "\n".join(lines).rstrip("\n") + "\n")
