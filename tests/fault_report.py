"""The fault-injection table: each case's (damage, command) and the download cases' bytes travel on its test report,
so the table printed at the end of a run counts every case once, in one process or across pytest-xdist workers.

Its hooks live in tests/conftest.py's namespace (imported there): under xdist the controller, which prints the
summary, loads only that conftest, not tests/faults/conftest.py.
"""

from __future__ import annotations

from collections import defaultdict

import pytest

# damage class -> what it is (docs/reliability.md has the same table)
DAMAGE = {
    "data-loss": "an output replaces what it did not write",
    "crash": "a kill at any point of a long write; the rerun must finish byte-identically",
    "unsafe-name": "names read from input files used as paths",
    "bad-value": "values and shapes of inputs unchecked",
    "output-path": "an output path that is a file, read-only, under a file, or a corrupt earlier run",
    "wrong-blame": "the error names another file than the one at fault",
    "false-fix": "a fix that the message names does not fix",
    "concurrency": "two runs into one output",
    "silent": "a surprise with exit 0 and no word",
    "lenient-check": "a checker that stops at the first problem",
    "simulator": "the synthetic generator fails on a valid setting",
    "memory": "memory that grows with the sequence length",
}
_results: dict[tuple[str, str], list[bool]] = defaultdict(list)
SERVED: list[tuple[str, int, int]] = []  # download cases: (case, bytes of the files, bytes the server sent)
_served: list[tuple[str, int, int]] = []  # the same rows, gathered from the reports where the summary is printed


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "fault(damage, command): a fault-injection case of docs/reliability.md")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]):  # type: ignore[no-untyped-def]
    """Tag a fault case's report with its (damage, command) and the bytes its download logged: a report is what
    pytest-xdist sends from a worker to the process that prints the summary."""
    outcome = yield
    report = outcome.get_result()
    marker = item.get_closest_marker("fault")
    if marker is not None and report.when == "call":
        report.user_properties.append(("fault", (marker.args[0], marker.args[1])))
        report.user_properties.extend(("served", row) for row in SERVED)
        SERVED.clear()


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    """Count each fault case once, where the summary is printed (this process, or xdist's controller)."""
    for key, value in report.user_properties:
        if key == "fault":
            _results[tuple(value)].append(report.passed)  # type: ignore[arg-type]
        elif key == "served":
            _served.append(tuple(value))  # type: ignore[arg-type]


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    if not _results or hasattr(terminalreporter.config, "workerinput"):  # an xdist worker prints nothing
        return
    commands = sorted({command for _, command in _results})
    write = terminalreporter.write_line
    write("")
    write("fault-injection cases, held/cases (damage x command):")
    widths = [max(len(c), 5) for c in commands]
    write(" | ".join(["damage".ljust(14), *(c.ljust(w) for c, w in zip(commands, widths))]))
    for damage in DAMAGE:
        cells = []
        for command, width in zip(commands, widths):
            runs = _results.get((damage, command), [])
            cells.append((f"{sum(runs)}/{len(runs)}" if runs else "").ljust(width))
        if any(c.strip() for c in cells):
            write(" | ".join([damage.ljust(14), *cells]))
    total = [r for runs in _results.values() for r in runs]
    write(f"held {sum(total)} of {len(total)} cases")
    if _served:
        write("")
        write("download fault cases: bytes served against the files' bytes")
        write(f"  {'case':62} {'files':>12} {'served':>12} {'ratio':>7}")
        for case, files, served in _served:
            write(f"  {case:62} {files:12,d} {served:12,d} {served / files:7.3f}")
