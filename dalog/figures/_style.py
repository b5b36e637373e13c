"""Publication defaults shared by every figure: sizes, fonts, colours, caption, saving.

Figures are built with matplotlib's object-oriented API (:class:`matplotlib.figure.Figure`
on the Agg canvas, never pyplot's global state) inside :func:`style`, which sets fonts
readable at the printed size: a single-column figure is :data:`SINGLE` = 3.4 in wide, a
double-column one :data:`DOUBLE` = 7.0 in; text is 7-8 pt. PDF and SVG are vector (text
kept as text: ``pdf.fonttype`` 42, ``svg.fonttype`` none); PNG is 300 dpi.

Every figure carries a caption line at its foot naming the file, participant, learner and
parameters (:func:`caption`); the same text is stored as the figure's ``Title``/
``Description`` metadata in PDF and SVG.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Final, cast

import matplotlib

matplotlib.use("Agg")

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from dalog.errors import DalogError, OutputExistsError
from dalog.run import fsio

SINGLE: Final = 3.4  # in: one column of a two-column paper
DOUBLE: Final = 7.0  # in: the full text width
FORMATS: Final = ("png", "svg", "pdf")
DPI: Final = 300

#: The paper's colours and markers (Fig. 3, Figs. 8-10).
POSITIVE: Final = "#1f5fbf"   # reward +1: blue circle
NEGATIVE: Final = "#d62728"   # reward -1: red triangle
PROCESS: Final = "#2ca02c"    # Fig. 3's green line
VARIANT_STYLE: Final[Mapping[str, Mapping[str, Any]]] = {
    "": {"color": "#1f5fbf", "marker": "o", "label": "before split"},
    "yes": {"color": "#8c510a", "marker": "D", "label": "Yes-utterances"},
    "no": {"color": "#2ca02c", "marker": "x", "label": "No-utterances"},
}
LABEL_COLOR: Final[Mapping[str, str]] = {"yes": "#1f5fbf", "no": "#d95f02"}
PAPER: Final = "#111111"
CAPTION_GID: Final = "dalog-caption"
SIMULATED: Final = "#1f5fbf"

RC: Final[dict[str, Any]] = {
    "font.family": "DejaVu Sans",
    "font.size": 7.5,
    "axes.titlesize": 8.0,
    "axes.labelsize": 7.5,
    "xtick.labelsize": 7.0,
    "ytick.labelsize": 7.0,
    "legend.fontsize": 6.5,
    "legend.frameon": False,
    "axes.linewidth": 0.6,
    "axes.spines.top": False,
    "xtick.major.width": 0.6,
    "ytick.major.width": 0.6,
    "xtick.major.size": 2.5,
    "ytick.major.size": 2.5,
    "lines.linewidth": 0.9,
    "lines.markersize": 2.8,
    "axes.grid": True,
    "grid.linewidth": 0.3,
    "grid.alpha": 0.5,
    "pdf.fonttype": 42,
    "ps.fonttype": 42,
    "svg.fonttype": "none",
    "savefig.dpi": DPI,
    "figure.dpi": 100,
}


@contextlib.contextmanager
def style() -> Iterator[None]:
    """The publication defaults, for building and saving one figure."""
    with matplotlib.rc_context(cast(Any, RC)):
        yield


def as_int(value: object) -> int:
    """A session info value (turns, seed) as an int (0 when missing)."""
    return int(value) if isinstance(value, int | float) else 0


def new_figure(width: float, height: float) -> Figure:
    """A figure on the Agg canvas (no pyplot), ``constrained`` layout."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def figure_legend(fig: Figure, *, ncols: int | None = None,
                  axes: Sequence[Any] | None = None) -> None:
    """One legend above the panels (outside them), one entry per distinct label over
    every axes of ``fig`` (or ``axes``), in the order they were drawn."""
    seen: dict[str, Any] = {}
    for ax in fig.axes if axes is None else axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(label, handle)
    if seen:
        wide = fig.get_figwidth() > SINGLE + 0.1
        fig.legend(list(seen.values()), list(seen), loc="outside upper center",
                   ncols=ncols or min(len(seen), 4 if wide else 2))


def caption(info: Mapping[str, object], *, what: str = "", extra: str = "") -> str:
    """``file · participant · learner · parameters`` (+ seed, teacher, ``extra``)."""
    parts = [what] if what else []
    parts += [f"file {info.get('file')}", f"participant {info.get('participant')}",
              f"learner {info.get('learner')}"]
    if info.get("teacher"):
        parts.append(f"simulated teacher {info['teacher']}")
    if info.get("seed") is not None:
        parts.append(f"seed {info['seed']}")
    if info.get("params"):
        parts.append(f"parameters {info['params']}")
    if extra:
        parts.append(extra)
    return " · ".join(str(p) for p in parts)


def many_caption(info: Any, *, what: str = "", extra: str = "") -> str:
    """The caption of a figure over many sessions (``info``: a ``session_info`` frame):
    their files, participants, learners, and parameters when they all share them."""
    from dalog.run.progress import describe_files

    files = info["file"].to_list()
    learners = sorted(set(info["learner"].to_list()))
    parts = [what] if what else []
    named = describe_files(files) if any("/" in f for f in files) or len(files) <= 3 \
        else f"{len(files):,} files"
    parts.append(f"{len(files):,} session{'s' if len(files) != 1 else ''} ({named})")
    people = info["participant"].unique(maintain_order=True).to_list()
    parts.append(f"participants {', '.join(people)}" if len(people) <= 6
                 else f"{len(people):,} participants")
    parts.append(f"learner{'s' if len(learners) > 1 else ''} {', '.join(learners)}")
    per = info.select("learner", "params").unique().sort("learner")
    if per["params"].n_unique() == 1:
        parts.append(f"parameters {per['params'][0]}")
    elif per["learner"].n_unique() == per.height:  # one set per learner
        parts += [f"{lrn} parameters {p}" for lrn, p in per.iter_rows()]
    else:
        parts.append(f"parameters differ between sessions ({per.height} sets)")
    if extra:
        parts.append(extra)
    return " · ".join(parts)


def add_caption(fig: Figure, text: str, *, width: float) -> None:
    """Write ``text`` as the figure's foot line, wrapped to the figure's width."""
    import textwrap

    chars = max(40, int(width * 21))  # ~21 characters per inch at 5.5 pt
    wrapped = "\n".join(textwrap.wrap(text, chars, break_on_hyphens=False))
    label = fig.supxlabel(wrapped, fontsize=5.5, color="#444444", ha="left", x=0.01)
    label.set_gid(CAPTION_GID)


def caption_of(fig: Figure) -> str:
    """The caption given to :func:`add_caption`, unwrapped ("" when there is none)."""
    label = getattr(fig, "_supxlabel", None)  # the foot line (no public getter for it)
    if label is None or label.get_gid() != CAPTION_GID:
        return ""
    return " ".join(label.get_text().split("\n"))


def outputs(out: Path, formats: Sequence[str] | None) -> list[Path]:
    """The files a figure goes to: ``out`` with each format's suffix.

    ``out`` with a known suffix and no ``formats`` means that one format only.
    """
    suffix = out.suffix.lstrip(".").lower()
    if suffix and suffix not in FORMATS and not suffix.isdigit():  # (f.bmp; but S1.5 is a stem)
        raise DalogError(f"{out}: a figure is written as {', '.join(FORMATS)}: give -o "
                         "without a suffix (all three) or with one of them")
    if formats is None or not formats:
        formats = (suffix,) if suffix in FORMATS else FORMATS
    bad = [f for f in formats if f not in FORMATS]
    if bad:
        raise DalogError(f"--format {','.join(bad)}: expected some of {', '.join(FORMATS)}")
    stem = out.with_suffix("") if suffix in FORMATS else out
    return [stem.with_name(f"{stem.name}.{f}") for f in dict.fromkeys(formats)]


def check_outputs(paths: Sequence[Path], *, overwrite: bool) -> None:
    """OutputExistsError (one line) when a target exists and ``overwrite`` is off;
    OutputError when its folder does not exist (dalog never makes a missing parent)."""
    from dalog.errors import OutputError

    for p in paths:
        if not p.absolute().parent.is_dir():
            raise OutputError(f"{p}: the folder {p.absolute().parent} does not exist")
    existing = [p for p in paths if p.exists()]
    if existing and not overwrite:
        names = ", ".join(str(p) for p in existing[:3])
        more = f" and {len(existing) - 3} more" if len(existing) > 3 else ""
        raise OutputExistsError(f"{names}{more}: exists (use --force to overwrite)")
    for p in paths:
        if p.is_dir():
            raise OutputExistsError(f"{p}: is a directory")


#: Per format: the caption as title, no creation date (the same figure, the same bytes).
def _metadata(fmt: str, title: str) -> dict[str, str | None]:
    """A saved figure's metadata in ``fmt`` (one of :data:`FORMATS`): its caption as the
    title and no date, so that the same figure of the same data is the same file."""
    by_format: dict[str, dict[str, str | None]] = {
        "pdf": {"Title": title, "Creator": "dalog", "CreationDate": None},
        "svg": {"Title": title, "Creator": "dalog", "Date": None},
        "png": {"Title": title, "Software": "dalog"}}
    return by_format[fmt]


def save(fig: Figure, paths: Sequence[Path]) -> list[Path]:
    """Write ``fig`` to every path (format from the suffix), each atomically."""
    meta_text = caption_of(fig)
    written = []
    with style():
        for path in paths:
            fmt = path.suffix.lstrip(".")
            with fsio.atomic_path(path, overwrite=True) as tmp:  # (refused before: check)
                fig.savefig(tmp, format=fmt, metadata=_metadata(fmt, meta_text))
            written.append(path)
    return written
