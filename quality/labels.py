"""Which runs the quality verbs read, and what class each one is.

The rule (README "Tightening templates from your own controller", docs/quality.md):

* Folders are walked recursively, following symlinked folders (each real folder once, so a link
  loop ends). Curve files are ``.json`` (CS351/Nexo), ``.csv``, ``.txt`` and ``.tsv`` (any case);
  every other file is skipped and named in one note.
* A file's own label (CS351 ``result``) is never overwritten by a folder that is not a class name.
* A folder name is a class name when it spells a good run (``ok``, ``good``, ``io``, ``pass``),
  a failure (``nok``, ``nio``, ``not_ok``, ``bad``, ``fail``, ``failures``, ``reject``, ...,
  ``cross_thread`` / ``cross-thread``, ``free_spin``, ``rehit``, ``stripped``; any name with one of
  ``FAILURE_WORDS`` as a word), or a label of the templates being evaluated. Case, ``-``, spaces
  and dots do not matter (``Cross-Thread`` is ``cross_thread``); generic failure spellings are the
  class ``nok``, good spellings ``ok``. Any folder on the way to the file may name the class
  (``line1/nok/run.json`` is ``nok``); two different class folders on one path are refused.
* A folder class that disagrees with the file's own label (an export saying NOK in ``ok/``) is
  refused when labels are needed, and is a failure under ``fit --good``.
* Labelled teaching and ``evaluate``: a sub-folder whose name is no class name (a date, a line,
  a station) is never a class. Only a first-level sub-folder spelled like a class (letters and
  ``_`` only, no digits) holding unlabelled files becomes a new failure class, with a note; any
  other unknown folder holding an unlabelled file is refused.
* ``fit --good``: a run its export or any of its folders calls a failure, or whose export's
  ``result`` is not a known value, is skipped with a note; folders that are no class name are
  read as good runs and named in a note.
"""
from __future__ import annotations

import os
import re
import sys
from pathlib import Path

from models.errors import InputError

OK_NAMES = {"ok", "good", "io", "i_o", "pass", "passed", "accepted", "accept"}
# generic failure spellings: the class "nok"
NOK_NAMES = {"nok", "n_ok", "not_ok", "notok", "nio", "n_io", "not_io", "ng", "bad", "fail", "fails", "failed",
             "failure", "failures", "reject", "rejects", "rejected", "error", "errors", "defect", "defects",
             "defective", "scrap", "faulty", "fault", "faults", "abort", "aborted", "aborts"}
# named failure classes (the simulated cell's and the usual shop-floor ones)
FAILURE_CLASSES = {"cross_thread", "crossthread", "cross_threaded", "free_spin", "freespin", "rehit", "stripped",
                   "stripping", "strip", "missing_screw", "no_screw", "worn_thread", "already_filled", "soft_joint",
                   "long_screw", "yielding_thread"}
# a folder name with one of these as a word is a failure (``nok_line2``, ``cross_thread_m3``)
FAILURE_WORDS = NOK_NAMES | FAILURE_CLASSES | {"cross", "nok", "nio", "stripped"}
_CUSTOM_CLASS = re.compile(r"^[a-z][a-z_]*$")


def normalise_name(name: str) -> str:
    return re.sub(r"[-\s.]+", "_", str(name).strip().lower()).strip("_")


def name_kind(name: str, known=()) -> tuple[str | None, str]:
    """(kind, label) of a folder or label name: kind 'ok', 'failure' or None (not a class name)."""
    n = normalise_name(name)
    known = {normalise_name(k): k for k in known}
    if n in known:              # a label of the templates being evaluated, as they spell it
        lab = known[n]
        return ("ok" if lab == "ok" or normalise_name(lab) in OK_NAMES else "failure"), lab
    if n in OK_NAMES:
        return "ok", "ok"
    if n in NOK_NAMES:
        return "failure", "nok"
    if n in FAILURE_CLASSES or set(n.split("_")) & FAILURE_WORDS:
        return "failure", n.replace("crossthread", "cross_thread").replace("freespin", "free_spin")
    return None, n


def label_kind(label: str | None) -> str | None:
    """'ok', 'failure' or None for a curve's label (a file's own or a folder's)."""
    if not label:
        return None
    k, _ = name_kind(label)
    return k or "failure"       # a taught failure class of the user's own naming


def walk_curve_files(inputs, notes: list | None = None) -> list[tuple[Path, tuple[str, ...]]]:
    """(file, folders between the given folder and the file) for every curve file; files given
    by name have no folders. Symlinked folders are followed, each real folder once."""
    from .readers import CURVE_SUFFIXES

    out, skipped, loops = [], [], []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            seen = set()
            found = []
            for root, dirs, files in os.walk(p, followlinks=True):
                real = os.path.realpath(root)
                if real in seen:
                    loops.append(root)
                    dirs[:] = []
                    continue
                seen.add(real)
                dirs.sort()
                for name in files:
                    f = Path(root) / name
                    if name == "SOURCE.md":
                        continue
                    if not f.is_file():
                        continue
                    if f.suffix.lower() in CURVE_SUFFIXES and not name.startswith("."):
                        found.append((f, tuple(f.relative_to(p).parts[:-1])))
                    else:
                        skipped.append(str(f))
            out.extend(sorted(found, key=lambda x: str(x[0])))
        elif p.is_file():
            out.append((p, ()))
        else:
            raise InputError(str(p), "input", "no such file or folder")
    msgs = []
    if skipped:
        skipped.sort()
        names = ", ".join(skipped[:6]) + (f" and {len(skipped) - 6} more" if len(skipped) > 6 else "")
        msgs.append(f"note: skipped {len(skipped)} file(s) that are not curve files "
                    f"({', '.join(CURVE_SUFFIXES)}): {names}")
    if loops:
        msgs.append(f"note: folder(s) reached again through a symlink, read once: {', '.join(loops[:4])}")
    _emit(msgs, notes)
    if not out:
        raise InputError(", ".join(map(str, inputs)) or "-", "input", "no curve files found")
    return out


def _emit(msgs, notes):
    for m in msgs:
        if notes is not None:
            notes.append(m)
        else:
            print(m, file=sys.stderr)


def collect_curve_files(inputs) -> list[tuple[Path, str | None]]:
    """Kept for callers of the first API: (file, the class its folders name, or None)."""
    out = []
    for f, parts in walk_curve_files(inputs):
        labs = [lab for k, lab in (name_kind(x) for x in parts) if k]
        out.append((f, labs[-1] if labs else None))
    return out


def resolve_label(own: str | None, parts: tuple[str, ...], src: str, mode: str, known=()):
    """(label, unknown folders, new class?) of one file. ``mode``: 'labelled' (fit, evaluate: refuse what
    cannot be told), 'good' (fit --good: a failure anywhere wins) or 'any' (classify: never raise)."""
    kinds = [(x, *name_kind(x, known)) for x in parts]
    classes = [(x, k, lab) for x, k, lab in kinds if k]
    unknown = [x for x, k, _ in kinds if not k]
    own_kind = label_kind(own)
    if mode == "good":
        fails = [lab for _, k, lab in classes if k == "failure"]
        if own_kind == "failure":
            return own, unknown, False
        if fails:
            return fails[-1], unknown, False
        return (own or "ok"), unknown, False
    labs = {lab for _, _, lab in classes}
    if len(labs) > 1:
        if mode == "any":
            return own, unknown, False
        raise InputError(src, "label", f"two class folders on one path ({', '.join(repr(x) for x, _, _ in classes)})")
    if classes:
        x, k, lab = classes[-1]
        if own_kind and own_kind != k:
            if mode == "any":
                return own, unknown, False
            raise InputError(src, "label", f"the folder {x!r} says {lab!r} but the file's own result says {own!r}: "
                                           "move the file to the folder of its class")
        return (own if (k == "ok" and own) else lab), unknown, False
    if own is not None or not unknown:
        return own, unknown, False
    first = normalise_name(parts[0])
    if len(parts) == 1 and _CUSTOM_CLASS.match(first):
        return first, [], True      # a first-level folder spelled like a class: the user's own class
    if mode == "any":
        return None, unknown, False
    raise InputError(src, "label", f"no label: the folder{'s' if len(parts) > 1 else ''} "
                                   f"{'/'.join(parts)!r} {'are' if len(parts) > 1 else 'is'} not a class name "
                                   "(ok/, nok/, cross_thread/, ...; a date or a line is not a class); put the file "
                                   "in a sub-folder named after its class or use a format that carries one")


def load_curves(inputs, need_label: bool = False, good: bool = False, known_labels=(), notes: list | None = None):
    """Read every curve of ``inputs`` and give it its class by the rule above. ``need_label``:
    labelled teaching or evaluate (refuse what cannot be told); ``good``: ``fit --good`` (labels
    say only which runs are failures); neither: classify (labels are informative only).
    Notes (skipped files, folders that are no class name, new classes) go to ``notes`` or stderr."""
    from .readers import read_curve

    mode = "good" if good else ("labelled" if need_label else "any")
    curves, odd, custom = [], {}, {}
    msgs: list[str] = []
    for f, parts in walk_curve_files(inputs, msgs):
        c = read_curve(f)
        own = c.label
        label, unknown, new = resolve_label(own, parts, str(f), mode, known_labels)
        for x in unknown:
            odd.setdefault(x, str(f))
        if new:
            custom.setdefault(label, str(f))
        c.label = label
        if mode == "good" and own is None and c.meta.get("result_unknown") and label_kind(label) != "failure":
            c.meta["skip_reason"] = f"its export's result {c.meta.get('result')!r} is not OK/NOK"
        if need_label and not c.label:
            why = (f"its export's result {c.meta.get('result')!r} is neither OK nor NOK (NIO, IO, true, false)"
                   if c.meta.get("result_unknown") else "")
            raise InputError(str(f), "label", (why + "; " if why else "") + "no label: put the file in a sub-folder "
                                              "named after its class (ok/, cross_thread/, ...) or use a format "
                                              "that carries one")
        curves.append(c)
    if odd and mode != "any":
        names = ", ".join(repr(x) for x in list(odd)[:6])
        if mode == "good":
            msgs.append(f"note: --good reads the runs in folder(s) {names} as good: not a class name "
                        "(ok/, nok/, cross_thread/, ...); a run whose export or folder calls it a failure is skipped")
        else:
            msgs.append(f"note: folder(s) {names} are not class names: their runs keep the label their folder "
                        "of a class or their own export gives")
    if custom and mode == "labelled":
        msgs.append(f"note: sub-folder(s) {', '.join(repr(x) for x in custom)} are not known class names: "
                    "read as failure class(es) of that name")
    _emit(msgs, notes)
    return curves
