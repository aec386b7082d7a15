"""Fill the tables in README.md and docs/*.md from the Markdown the measuring commands write.

Usage:
    python analysis/docs_tables.py                 # run the commands into results/docs/, then fill
    python analysis/docs_tables.py --from DIR      # fill from results DIR/ written earlier
    python analysis/docs_tables.py --from DIR --check   # exit 1 if a file would change
    python analysis/docs_tables.py --from DIR --only torque2.5_table   # fill only the named regions

A table in the docs sits between two marker lines::

    <!-- BEGIN scenarios_table -->
    ...written by this script, never by hand...
    <!-- END scenarios_table -->

Each region name is one entry of :data:`REGIONS`: the command that measures it
and what in DIR it reads. DIR holds what those commands write:

    DIR/compare/           python -m acrobot_drake.compare --out DIR/compare
    DIR/torque3/           python -m acrobot_drake.compare --torque-limit 3 --out DIR/torque3
    DIR/torque2.5/         python -m acrobot_drake.compare --torque-limit 2.5 --out DIR/torque2.5
    DIR/scenarios/table.md python -m acrobot_drake.scenarios_table --out DIR/scenarios
    DIR/bench/bench.md     python -m acrobot_drake.bench --no-sweep --no-peers --out DIR/bench
    DIR/bench/nmpc.md      (the same run: its nmpc section; bench.md's state-set table is its own region)
    DIR/nmpc_edge/         python -m acrobot_drake.compare --controllers lqr,mpc,nmpc --x0 0.03 0 0 0
                               --torque-limit 3 --out DIR/nmpc_edge
    DIR/nmpc_demo/         the same from --x0 0.026 0 0 0, --out DIR/nmpc_demo
    DIR/paper_weights.md   python -m acrobot_drake.paper_weights   (its stdout)
    DIR/sweep/summary.md   python -m acrobot_drake.sweep --out DIR/sweep

The compare folders are turned into Markdown by ``analysis/reproduction_table.py``
(from their metrics.json and scenario.yaml). Without ``--from`` every command
above is run once (several minutes on a 2-core machine; the benchmark is most of it).

Exit status: 0 done (or, with --check, nothing would change), 1 a file would
change (--check) or a command failed, 2 bad input (a missing result, a
malformed or unknown region).
"""

import argparse
import re
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))

DEFAULT_OUT = Path("results") / "docs"

#: ``<!-- BEGIN name -->`` / ``<!-- END name -->``, alone on their line.
MARKER = re.compile(r"^<!-- (BEGIN|END) ([A-Za-z0-9_.\-]+) -->$")


class DocsError(Exception):
    """A missing result or a malformed region (exit status 2)."""


@dataclass(frozen=True)
class Region:
    """One generated table.

    Attributes:
        command: the command (run from the repository's root) that writes the
            result it is made from, with ``{dir}`` for the results folder.
        read: ``read(dir) -> Markdown text`` of the region's body.
    """

    command: str
    read: Callable[[Path], str]


def _file(relative: str) -> Callable[[Path], str]:
    def read(folder: Path) -> str:
        path = folder / relative
        if not path.is_file():
            raise DocsError(f"no {relative} in {str(folder)!r} (run the command that writes it, or omit --from)")
        return path.read_text().strip()

    return read


#: The line that opens the state-set table in bench.md (acrobot_drake/bench/exact.py's format_markdown).
STATE_SETS_START = "State sets, N = "


def _bench(part: str) -> Callable[[Path], str]:
    """bench.md's main tables (``part="main"``) or its state-set table (``"state_sets"``)."""

    def read(folder: Path) -> str:
        text = _file("bench/bench.md")(folder)
        lines = text.splitlines()
        start = next((i for i, ln in enumerate(lines) if ln.startswith(STATE_SETS_START)), None)
        if part == "main":
            return text if start is None else "\n".join(lines[:start]).strip()
        if start is None:
            raise DocsError(f"bench/bench.md in {str(folder)!r} has no state-set table (run without --no-state-sets)")
        return "\n".join(lines[start:]).strip()

    return read


def _sweep_table(folder: Path) -> str:
    """The area table and the certified set's paragraph of the default sweep's summary.md."""
    text = _file("sweep/summary.md")(folder)
    lines = text.splitlines()
    table = [ln for ln in lines if ln.startswith("|")]
    certified = [ln for ln in lines if ln.startswith("Clipped LQR at")]
    return "\n".join(table + ([""] + certified if certified else []))


def _reproduction(relative: str) -> Callable[[Path], str]:
    def read(folder: Path) -> str:
        import reproduction_table

        path = folder / relative
        if not (path / "metrics.json").is_file():
            raise DocsError(f"no {relative}/metrics.json in {str(folder)!r}")
        return reproduction_table.table(path).strip()

    return read


#: Scenarios and columns of the scenario table that the README's short answer quotes.
KEY_SCENARIOS = ("paper", "torque-limited", "push", "realistic")
KEY_COLUMNS = ("scenario", "controller", "balanced", "max \\|u\\| (N·m)", "at limit (%)", "cost Σ xᵀQx + R u²")


def _cells(line: str) -> list[str]:
    # Split a Markdown table row on unescaped pipes.
    return [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]


def key_figures(folder: Path) -> str:
    """The README's excerpt of the scenario table: some rows, some columns, as written."""
    lines = [ln for ln in _file("scenarios/table.md")(folder).splitlines() if ln.startswith("|")]
    if len(lines) < 3:
        raise DocsError("scenarios/table.md holds no table")
    header = _cells(lines[0])
    try:
        columns = [header.index(c) for c in KEY_COLUMNS]
    except ValueError as e:
        raise DocsError(f"scenarios/table.md lacks a column the README quotes: {e}") from None
    rows = [_cells(ln) for ln in lines[2:]]
    out = ["| " + " | ".join(KEY_COLUMNS) + " |", "|" + "---|" * len(KEY_COLUMNS)]
    for scenario in KEY_SCENARIOS:
        chosen = [r for r in rows if r[0] == f"`{scenario}`"]
        if not chosen:
            raise DocsError(f"scenarios/table.md has no row for scenario {scenario!r}")
        out += ["| " + " | ".join(r[i] for i in columns) + " |" for r in chosen]
    return "\n".join(out)


REGIONS: dict[str, Region] = {
    "key_figures": Region("python -m acrobot_drake.scenarios_table --out {dir}/scenarios", key_figures),
    "reproduction_table": Region("python -m acrobot_drake.compare --out {dir}/compare", _reproduction("compare")),
    "torque3_table": Region(
        "python -m acrobot_drake.compare --torque-limit 3 --out {dir}/torque3", _reproduction("torque3")
    ),
    "torque2.5_table": Region(
        "python -m acrobot_drake.compare --torque-limit 2.5 --out {dir}/torque2.5", _reproduction("torque2.5")
    ),
    "paper_weights_table": Region(
        "python -m acrobot_drake.paper_weights > {dir}/paper_weights.md", _file("paper_weights.md")
    ),
    "scenarios_table": Region(
        "python -m acrobot_drake.scenarios_table --out {dir}/scenarios", _file("scenarios/table.md")
    ),
    "bench_table": Region("python -m acrobot_drake.bench --no-sweep --out {dir}/bench", _bench("main")),
    "state_sets_table": Region("python -m acrobot_drake.bench --no-sweep --out {dir}/bench", _bench("state_sets")),
    "nmpc_bench_table": Region("python -m acrobot_drake.bench --no-sweep --out {dir}/bench", _file("bench/nmpc.md")),
    "nmpc_edge_table": Region(
        "python -m acrobot_drake.compare --controllers lqr,mpc,nmpc --x0 0.03 0 0 0 --torque-limit 3 "
        "--out {dir}/nmpc_edge",
        _reproduction("nmpc_edge"),
    ),
    "sweep_summary": Region("python -m acrobot_drake.sweep --out {dir}/sweep", _sweep_table),
    "nmpc_demo_table": Region(
        "python -m acrobot_drake.compare --controllers lqr,mpc,nmpc --x0 0.026 0 0 0 --torque-limit 3 "
        "--out {dir}/nmpc_demo",
        _reproduction("nmpc_demo"),
    ),
}


def doc_files(root: Path = ROOT) -> list[Path]:
    """README.md and every docs/*.md."""
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def regions_of(text: str, *, where: str = "") -> list[tuple[str, int, int]]:
    """(name, begin line index, end line index) of every marked region in ``text``.

    Raises:
        DocsError: an END without its BEGIN, a BEGIN inside another region or
            never closed, a name used twice, or a name not in :data:`REGIONS`.
    """
    found, open_name, open_at = [], None, -1
    for i, line in enumerate(text.splitlines()):
        m = MARKER.match(line.strip())
        if not m:
            if "<!-- BEGIN" in line or "<!-- END" in line:
                raise DocsError(f"{where}:{i + 1}: a marker must be alone on its line: {line.strip()!r}")
            continue
        kind, name = m.groups()
        if kind == "BEGIN":
            if open_name is not None:
                raise DocsError(f"{where}:{i + 1}: BEGIN {name} inside region {open_name}")
            if name not in REGIONS:
                raise DocsError(f"{where}:{i + 1}: unknown region {name!r}; known: {', '.join(REGIONS)}")
            if any(n == name for n, _, _ in found):
                raise DocsError(f"{where}:{i + 1}: region {name} appears twice")
            open_name, open_at = name, i
        else:
            if name != open_name:
                raise DocsError(f"{where}:{i + 1}: END {name} without its BEGIN")
            found.append((name, open_at, i))
            open_name = None
    if open_name is not None:
        raise DocsError(f"{where}: region {open_name} is never closed")
    return found


def fill(text: str, bodies: dict[str, str], *, where: str = "") -> str:
    """``text`` with every marked region's body replaced by ``bodies[name]`` (regions not in it are kept)."""
    lines = text.splitlines()
    for name, begin, end in reversed(regions_of(text, where=where)):
        if name in bodies:
            lines[begin + 1 : end] = bodies[name].splitlines()
    return "\n".join(lines) + ("\n" if text.endswith("\n") else "")


def run_commands(folder: Path, only: set[str] | None = None) -> None:
    """Runs every command of :data:`REGIONS` (or of the ``only`` ones) once (regions of one run share it)."""
    folder.mkdir(parents=True, exist_ok=True)
    done = set()
    for name, region in REGIONS.items():
        if only is not None and name not in only:
            continue
        command = region.command.format(dir=folder)
        if command in done:
            continue
        done.add(command)
        print(f"$ {command}", file=sys.stderr, flush=True)
        argv, _, target = command.partition(" > ")
        stdout = open(target, "w") if target else subprocess.DEVNULL  # noqa: SIM115
        try:
            status = subprocess.run([sys.executable, *argv.split()[1:]], cwd=ROOT, stdout=stdout).returncode
        finally:
            if target:
                stdout.close()
        if status != 0:
            raise RuntimeError(f"{command!r} exited with status {status}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="analysis/docs_tables.py", description=__doc__.splitlines()[0])
    parser.add_argument("--from", dest="source", type=Path, metavar="DIR", help="results written earlier (no runs)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR", help=f"where runs go ({DEFAULT_OUT})")
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if a file would change")
    parser.add_argument(
        "--only", metavar="NAMES", help="comma-separated region names: fill (and, without --from, measure) only these"
    )
    args = parser.parse_args(argv)
    try:
        files = {path: path.read_text() for path in doc_files()}
        wanted = {name for path, text in files.items() for name, _, _ in regions_of(text, where=str(path))}
        only = None
        if args.only is not None:
            only = {n.strip() for n in args.only.split(",") if n.strip()}
            unknown = sorted(only - set(REGIONS))
            if unknown:
                raise DocsError(f"--only: unknown region {', '.join(unknown)}; known: {', '.join(REGIONS)}")
            wanted &= only
        folder = args.source
        if folder is None:
            folder = args.out if args.out.is_absolute() else ROOT / args.out
            run_commands(folder, only=only)
        bodies = {name: REGIONS[name].read(folder) for name in sorted(wanted)}
        changed = []
        for path, text in files.items():
            new = fill(text, bodies, where=str(path))
            if new != text:
                changed.append(path.relative_to(ROOT))
                if not args.check:
                    path.write_text(new)
    except DocsError as e:
        print(f"{parser.prog}: error: {e}", file=sys.stderr)
        return 2
    except RuntimeError as e:
        print(f"{parser.prog}: error: {e}", file=sys.stderr)
        return 1
    verb = "would change" if args.check else "changed"
    print(f"{verb}: {', '.join(map(str, changed)) or 'nothing'}", file=sys.stderr)
    return 1 if args.check and changed else 0


if __name__ == "__main__":
    sys.exit(main())
