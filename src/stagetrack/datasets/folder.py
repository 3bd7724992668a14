"""A data folder, resolved once: which datasets it holds, their classes, and the recognizer outputs.

Recognised layouts: an IKEA ASM folder (holding ``gt_segments.json``), an HA4M folder (ground truth
of either release somewhere below it), or a parent holding ``ikea_asm/`` and/or ``ha4m/``.
Recognizer outputs (:mod:`stagetrack.datasets.recognizers`) are found in a ``predictions/``
folder of either dataset, or given by path.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from stagetrack.datasets.ha4m import holds_ha4m, read_ha4m
from stagetrack.datasets.ikea_asm import GT_FILE, find_ikea_folder, folder_classes, read_ground_truth, untracked_furniture
from stagetrack.datasets.recognizers import HARD_SUFFIX, SOFT_SUFFIX, read_probabilities, read_results, trials_in_file
from stagetrack.errors import DataError
from stagetrack.observations import RecognizerOutputs
from stagetrack.task import Task, builtin_tasks, load_task
from stagetrack.trial import Trial

PREDICTIONS_DIR = "predictions"
LOOKED_FOR = (
    f"an IKEA ASM folder ({GT_FILE} here or in ikea_asm/), HA4M ground truth below it "
    "(GroundTruth/*.txt or IDU*/Labels.txt) or in ha4m/"
)


@dataclass(frozen=True)
class RecognizerFiles:
    """Where one recognizer's outputs are: its results JSON and probability files."""

    name: str
    results: tuple[Path, ...] = ()
    probabilities: tuple[Path, ...] = ()

    def files(self, soft: bool) -> tuple[Path, ...]:
        """The probability files if ``soft``, else the results files."""
        return self.probabilities if soft else self.results


@dataclass(frozen=True)
class DataFolder:
    """A dataset folder as found on disk; build it with :func:`open_data`."""

    path: Path
    ikea: Path | None
    ha4m: Path | None
    ikea_classes: Mapping[int, str] = field(default_factory=dict, repr=False)
    recognizers: Mapping[str, RecognizerFiles] = field(default_factory=dict)

    @property
    def datasets(self) -> tuple[str, ...]:
        """The datasets found: ``ikea_asm`` and/or ``ha4m``."""
        return tuple(name for name, where in (("ikea_asm", self.ikea), ("ha4m", self.ha4m)) if where)

    def classes(self, dataset: str) -> Mapping[int, str]:
        """Class id -> name of a dataset, as recognizer outputs label them."""
        if dataset == "ikea_asm":
            return self.ikea_classes
        if dataset == "ha4m":
            return load_task("ha4m_gear_train").actions
        raise DataError(f"{self.path}: no class list for dataset {dataset!r}")

    def trials(
        self, tasks: Sequence[str] | None = None, ha4m_split: str | None = "split1", with_skeleton: bool = False
    ) -> list[Trial]:
        """The trials of the built-in tasks (or only those named in ``tasks``) in the folder."""
        selected = _select_tasks(tasks)
        trials: list[Trial] = []
        ikea_tasks = [task for task in selected if task.dataset == "ikea_asm"]
        if self.ikea is not None and ikea_tasks:
            trials += read_ground_truth(self.ikea / GT_FILE, self.ikea_classes, ikea_tasks)
        if self.ha4m is not None:
            for task in (task for task in selected if task.dataset == "ha4m"):
                trials += read_ha4m(self.ha4m, task, ha4m_split, with_skeleton)
        found = {trial.task.name for trial in trials}
        missing = [task.name for task in selected if task.name not in found]
        if tasks is not None and missing:
            raise DataError(f"{self.path}: no trials of task(s) {', '.join(missing)}; looked for {LOOKED_FOR}")
        return trials

    def untracked_videos(self) -> dict[str, int]:
        """Furniture folder -> IKEA ASM videos that no built-in task covers (e.g. Kallax)."""
        return {} if self.ikea is None else untracked_furniture(self.ikea / GT_FILE, builtin_tasks("ikea_asm"))

    def recognizer_names(self, soft: bool = False) -> list[str]:
        """Recognizers with outputs in the folder (with probabilities, if ``soft``)."""
        return sorted(name for name, files in self.recognizers.items() if files.files(soft))

    def recognizer(self, name: str, trials: Sequence[Trial], soft: bool = False, outside: str = "drop") -> RecognizerOutputs:
        """The outputs of recognizer ``name`` for those of ``trials`` its files hold.

        ``name`` is a recognizer in the folder's ``predictions/`` or a path to outputs written
        elsewhere, with or without the suffix (``runs/x/predictions/stgcn`` reads
        ``stgcn.json`` or ``stgcn.probs.npz`` there). ``outside``: what the probabilities do with
        the classes outside the task (:meth:`~stagetrack.task.Task.action_probabilities`).
        """
        files = self._recognizer_files(name, soft)
        outputs = {}
        for path in files.files(soft):
            held = trials_in_file(path)
            covered = [t for t in trials if t.name in held]
            by_dataset: dict[str, list[Trial]] = {}
            for trial in covered:
                by_dataset.setdefault(trial.task.dataset, []).append(trial)
            for dataset, group in by_dataset.items():
                classes = self.classes(dataset)
                outputs |= read_probabilities(path, group, len(classes), outside) if soft else read_results(path, group, classes)
        return RecognizerOutputs(files.name, outputs, soft, outside)

    def _recognizer_files(self, name: str, soft: bool) -> RecognizerFiles:
        suffix = SOFT_SUFFIX if soft else HARD_SUFFIX
        files = self.recognizers.get(name)
        if files is not None and files.files(soft):
            return files
        path = Path(name.removesuffix(SOFT_SUFFIX).removesuffix(HARD_SUFFIX) + suffix)
        if path.is_file():
            return RecognizerFiles(path.name.removesuffix(suffix), **{"probabilities" if soft else "results": (path,)})
        where = " and ".join(str(d / PREDICTIONS_DIR) for d in (self.ikea, self.ha4m) if d)
        raise DataError(
            f"{where}: no {'class probabilities' if soft else 'results'} of recognizer {name!r} "
            f"(available: {', '.join(self.recognizer_names(soft)) or 'none'}; "
            f"or give the path of a {suffix} file, suffix optional)"
        )


def open_data(path: str | Path) -> DataFolder:
    """Resolve a data folder once: its datasets, IKEA ASM classes and recognizer outputs."""
    path = Path(path)
    if not path.exists():
        raise DataError(f"{path}: folder does not exist")
    if not path.is_dir():
        raise DataError(f"{path}: not a folder")
    ikea, ha4m = _dataset_folders(path)
    if ikea is None and ha4m is None:
        raise DataError(f"{path}: no dataset found; looked for {LOOKED_FOR}")
    return DataFolder(
        path=path,
        ikea=ikea,
        ha4m=ha4m,
        ikea_classes=folder_classes(ikea) if ikea is not None else {},
        recognizers=_find_recognizers([d / PREDICTIONS_DIR for d in (ikea, ha4m) if d is not None]),
    )


def _find_recognizers(folders: list[Path]) -> dict[str, RecognizerFiles]:
    found: dict[str, dict[str, list[Path]]] = {}
    for folder in (f for f in folders if f.is_dir()):
        for kind, suffix in (("probabilities", SOFT_SUFFIX), ("results", HARD_SUFFIX)):
            for path in sorted(folder.glob(f"*{suffix}")):
                found.setdefault(path.name.removesuffix(suffix), {"results": [], "probabilities": []})[kind].append(path)
    return {name: RecognizerFiles(name, tuple(f["results"]), tuple(f["probabilities"])) for name, f in found.items()}


def _select_tasks(names: Sequence[str] | None) -> list[Task]:
    tasks = builtin_tasks()
    if names is None:
        return tasks
    if isinstance(names, str):
        raise DataError(f"tasks: expected a list of task names, e.g. [{names!r}], got the string {names!r}")
    known = {task.name: task for task in tasks}
    unknown = [name for name in names if name not in known]
    if unknown:
        raise DataError(f"unknown task(s) {', '.join(unknown)}: expected built-in tasks {', '.join(known)}")
    return [known[name] for name in dict.fromkeys(names)]


def _dataset_folders(path: Path) -> tuple[Path | None, Path | None]:
    """The IKEA ASM and HA4M folders at ``path``, each None when absent."""
    ikea = find_ikea_folder(path)
    if ikea == path:
        return ikea, None
    if ikea is not None or (path / "ha4m").is_dir():
        ha4m = path / "ha4m"
        return ikea, ha4m if ha4m.is_dir() and holds_ha4m(ha4m) else None
    return None, path if holds_ha4m(path) else None
