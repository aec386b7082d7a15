"""Writing results: a whole folder, or nothing.

An output folder always holds exactly one complete run. Everything is written
into a staging folder beside it and swapped in as a whole only when complete
(:func:`replace_folder`): a failed or interrupted run (an error, SIGINT,
SIGTERM) leaves the earlier result untouched, with no staging debris, and a
new run never leaves an earlier run's files beside its own.

A folder is replaced only if it is empty or holds a result of the same tool
(its signature file: ``metrics.json`` for ``compare``), so ``--out`` can never
wipe a folder of other files.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

from acrobot_drake.checks import ScenarioError
from acrobot_drake.results.logs import write_csv
from acrobot_drake.results.plots import FIGURE_FILES, write_figures
from acrobot_drake.results.report import figure_subtitle
from acrobot_drake.scenario import Scenario, dump_scenario

#: The file that marks a folder as a ``compare`` result.
COMPARE_SIGNATURE = "metrics.json"


def check_output_folder(out_dir: Path, *, signature: str, option: str = "--out") -> None:
    """Refuses, before any work, an output folder that cannot take a result.

    Raises:
        ScenarioError: ``out_dir`` is a file, or a non-empty folder that is not
            a result of this tool (no ``signature`` file in it), or its parent
            is not a folder.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ScenarioError(f"{option} {str(out_dir)!r} is a file, not a folder")
    if out_dir.is_dir() and any(out_dir.iterdir()) and not (out_dir / signature).is_file():
        raise ScenarioError(
            f"{option} {str(out_dir)!r} is a folder of other files (no {signature}); it would be replaced "
            "as a whole, so name a new or empty folder or an earlier result"
        )
    parent = out_dir.absolute().parent
    for ancestor in (parent, *parent.parents):
        if ancestor.exists():
            if not ancestor.is_dir():
                raise ScenarioError(f"{option} {str(out_dir)!r}: {str(ancestor)!r} is a file, not a folder")
            break


def replace_folder(out_dir: Path, fill: Callable[[Path], None], *, signature: str) -> None:
    """Fills a new staging folder beside ``out_dir``, then swaps it in for ``out_dir``.

    Args:
        out_dir: the folder to (re)place; checked by :func:`check_output_folder`.
        fill: writes the folder's whole content into the (empty) folder it is given.
        signature: the file every result of this tool holds.
    """
    out_dir = Path(out_dir)
    check_output_folder(out_dir, signature=signature)
    parent = out_dir.absolute().parent
    parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}-staging-", dir=parent))
    old = None
    try:
        os.chmod(staging, 0o777 & ~_umask())  # mkdtemp's 0700 -> an ordinary folder's mode
        fill(staging)
        if not (staging / signature).is_file():
            raise RuntimeError(f"internal error: the result has no {signature}")
        if out_dir.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}-old-", dir=parent))
            os.replace(out_dir, old / out_dir.name)
        os.replace(staging, out_dir)
    except BaseException:
        if old is not None and not out_dir.exists():
            os.replace(old / out_dir.name, out_dir)  # put the earlier result back
        raise
    finally:
        shutil.rmtree(staging, ignore_errors=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def result_files(scenario: Scenario, *, plots: bool) -> list[str]:
    """The file names :func:`write_results_into` writes, in order."""
    names = [f"{name}.csv" for name in scenario.controllers] + ["metrics.json", "scenario.yaml"]
    return names + (list(FIGURE_FILES) if plots else [])


def write_results_into(comparison, folder: Path, *, plots: bool = True) -> list[str]:
    """Writes the logs, metrics, scenario and figures into the empty ``folder``; returns the names."""
    folder = Path(folder)
    for name, tr in comparison.trajectories.items():
        write_csv(folder / f"{name}.csv", tr)
    (folder / "metrics.json").write_text(json.dumps(comparison.metrics, indent=2, allow_nan=False) + "\n")
    (folder / "scenario.yaml").write_text(dump_scenario(comparison.scenario))
    if plots:
        write_figures(
            comparison.trajectories,
            folder,
            subtitle=figure_subtitle(comparison),
            torque_limit=comparison.scenario.torque_limit,
        )
    return result_files(comparison.scenario, plots=plots)


def write_results(
    comparison,
    out_dir: Path,
    *,
    plots: bool = True,
    extras: dict[Path, Callable[[Path], object]] | None = None,
) -> list[Path]:
    """Replaces ``out_dir`` with this comparison's results (all or nothing).

    Args:
        extras: more files, destination path -> a function writing that file's
            contents to the path it is given (the replay page, the animation).
            One inside ``out_dir`` is part of the folder; one elsewhere is
            written to a temporary file beside its destination first, and moved
            into place only once the folder is.

    Returns:
        The paths written: those in ``out_dir``, then the extras elsewhere.
    """
    out_dir = Path(out_dir)
    inside, outside = {}, {}
    for destination, write in (extras or {}).items():
        destination = Path(destination)
        if destination.absolute().parent == out_dir.absolute():
            inside[destination.name] = write
        else:
            outside[destination] = write
    names: list[str] = []

    def fill(folder: Path) -> None:
        names.extend(write_results_into(comparison, folder, plots=plots))
        for name, write in inside.items():
            write(folder / name)
            names.append(name)
        written = sorted(p.name for p in folder.iterdir())
        if written != sorted(names):
            raise RuntimeError(f"internal error: wrote {written}, expected {sorted(names)}")

    # Each extra elsewhere is written to its temporary file first; all of them replace their destinations
    # only when the stack closes without an exception, after the folder is in place.
    with contextlib.ExitStack() as stack:
        for destination, write in outside.items():
            write(stack.enter_context(atomic_path(destination)))
        replace_folder(out_dir, fill, signature=COMPARE_SIGNATURE)
    return [out_dir / name for name in names] + list(outside)


@contextlib.contextmanager
def atomic_path(destination):
    """Yields a temporary path beside ``destination`` to write to; on success it replaces ``destination``
    (an ordinary file's mode), on an exception it is removed and ``destination`` is left as it was."""
    destination = Path(destination)
    if destination.is_dir():
        raise ScenarioError(f"{str(destination)!r} is a folder; name a file")
    destination.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(
        prefix=f".{destination.stem}-", suffix=destination.suffix, dir=destination.parent
    )
    os.close(handle)
    try:
        yield Path(temporary)
        os.chmod(temporary, 0o666 & ~_umask())
        os.replace(temporary, destination)
    finally:
        Path(temporary).unlink(missing_ok=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
