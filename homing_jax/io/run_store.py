"""Writing a sweep's run directory: checkpoint units, their recovery, and the result files.

A batch's checkpoint is a *unit* of files (names as in :mod:`homing_jax.io.results`), written
in this order, each atomically:

1. the replay buffers ``ckpt/gXXX_bYYY_replay_cZZZZ.msgpack`` (only at chunks where due);
2. the learner ``learner/gXXX_bYYY_cZZZZ.msgpack``;
3. the current commit record ``ckpt/gXXX_bYYY.msgpack`` is renamed to ``...prev.msgpack``;
4. the new commit record ``ckpt/gXXX_bYYY.msgpack``: the carry without learner and replay,
   the metrics so far, ``chunk``, and the name, size and CRC-32 of the files of steps 1-2;
   writing it commits the unit;
5. files no record needs are deleted: learner files other than those of the two records,
   replay files other than the newest record's (a replay is GBs per run: one is kept, and
   the atomic write of the next already needs room for a second while it is written).

A kill anywhere leaves the last committed unit whole (its files are deleted only after the
next commit), so a resume repeats at most the chunks since. On resume each batch's newest
record is verified (it parses and its payload matches its own CRC-32, as every checkpoint
file's must on any read; its learner file has the recorded size and CRC; its replay
file the recorded size, its CRC being checked when it is read); when the newest unit is
missing, truncated or corrupt the previous one is used, else the batch restarts from scratch,
and one line on stderr names the file and what was done. A unit whose replay is gone keeps its
learner and robots and restarts the replay empty (as a unit saved without one does).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import tomllib
from pathlib import Path
from typing import Any

import jax
import numpy as np

from homing_jax.contract import reference_levels
from homing_jax.errors import UserError
from homing_jax.io import checkpoint
from homing_jax.io.results import SweepResults, read_toml, run_id, stale_configs, to_toml
from homing_jax.io.run_lock import RunLock
from homing_jax.io.run_outputs import write_metrics, write_summary
from homing_jax.io.spec_diff import spec_diff
from homing_jax.io.summary import pad_points


@dataclasses.dataclass(frozen=True)
class Unit:
    """A verified committed checkpoint unit of one batch. Attributes:
    record: its commit record (a batch checkpoint).
    chunk: chunks done at the unit.
    learner: its learner file.
    replay: the file record of its replay, if one was saved at ``chunk``.
    files: the file records of the unit (what the record lists).
    """

    record: Path
    chunk: int
    learner: Path
    replay: dict[str, Any] | None
    files: tuple[dict[str, Any], ...]


def _say(message: str) -> None:  # one line on stderr, also in quiet mode: a recovery is news
    print(f"homing-jax: {message}", file=sys.stderr, flush=True)


class RunStore:
    """Reads and writes one sweep's run directory (only process 0 writes on multi-host)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.writer = jax.process_index() == 0
        self.resume = False
        self.timings: list[dict[str, Any]] = []  # seconds per chunk step (this process)
        self.phases: dict[str, float] = {}  # seconds in the launcher's other phases (summed)
        # (group, batch) -> its newest unit (verified on resume, or just committed) and the
        # unit before it (the fallback, whose learner file pruning keeps)
        self._units: dict[tuple[int, int], Unit | None] = {}
        self._fallbacks: dict[tuple[int, int], Unit | None] = {}
        self.lock = RunLock(self.root)

    def close(self) -> None:
        """Release the run directory's lock (taken by :meth:`begin`)."""
        self.lock.release()

    def _ckpt(self, g: int, b: int) -> Path:
        return self.root / "ckpt" / f"g{g:03d}_b{b:03d}.msgpack"

    def _prev(self, g: int, b: int) -> Path:
        return self.root / "ckpt" / f"g{g:03d}_b{b:03d}.prev.msgpack"

    def _bulk(self, g: int, b: int, chunk: int) -> Path:
        return self.root / "ckpt" / f"g{g:03d}_b{b:03d}_replay_c{chunk:04d}.msgpack"

    def _learner_file(self, g: int, b: int, chunk: int) -> Path:
        return self.root / "learner" / f"g{g:03d}_b{b:03d}_c{chunk:04d}.msgpack"

    def _rel(self, path: Path) -> str:
        return path.relative_to(self.root).as_posix()

    def begin(self, spec: dict[str, Any], records: list[dict], seeds: int, resume: bool) -> None:
        """Take the directory's lock (:mod:`homing_jax.io.run_lock`; released by
        :meth:`close`), then create the directory (or check it matches ``spec`` when
        resuming, and delete the temporary files of killed writers).

        Raises:
            RunLockedError: another live process writes the directory (its pid named).
            UserError: a run is there already (not ``resume``), none is (``resume``), or
                its spec differs from ``spec`` (naming the keys).
        """
        text = to_toml(spec)
        spec_path, configs = self.root / "spec.toml", self.root / "configs.json"
        self.resume = resume
        if self.writer:  # held until close(): the checks below and every write are ours alone
            self.lock.acquire()
        runs = [
            {"run_id": run_id(r["config_id"], s), "config_id": r["config_id"], "seed": s}
            for r in records
            for s in range(seeds)
        ]
        doc = json.dumps({"configs": records, "runs": runs}, indent=1, default=str)
        if resume:
            if not spec_path.exists():
                raise ValueError(f"nothing to resume in {self.root} (no spec.toml)")
            if (diff := spec_diff(read_toml(spec_path), tomllib.loads(text))) is not None:
                raise UserError(
                    f"spec differs from the one in {spec_path}: {diff}; resume with the same "
                    "spec and overrides, or use another --out"
                )
            if self.writer:
                checkpoint.remove_stale_tmp(self.root)
                if (why := stale_configs(configs, doc)) is not None:  # rewritten before a chunk
                    _say(f"{why}; rewritten from spec.toml")
                    checkpoint.atomic_write_bytes(configs, doc.encode())
            return
        if spec_path.exists():
            raise ValueError(f"{self.root} already holds a sweep; pass --resume or another --out")
        if not self.writer:
            return
        if self.root.is_dir():  # a first launch killed inside its first writes left these
            checkpoint.remove_stale_tmp(self.root)
        checkpoint.atomic_write_bytes(configs, doc.encode())
        checkpoint.atomic_write_bytes(spec_path, text.encode())

    # ------------------------------------------------------------------------- units

    def _verify(self, g: int, b: int, path: Path) -> tuple[Unit | None, str | None]:
        """``(unit, None)`` when the record at ``path`` and its learner file are whole, else
        ``(None, why)`` naming the bad file."""
        if not path.exists():
            return None, f"{self._rel(path)}: missing"
        try:
            extra = checkpoint.load_extra(path)
            chunk = int(extra["chunk"])
        except checkpoint.CheckpointError as e:
            return None, f"{self._rel(path)}: {e.reason}"
        except (KeyError, TypeError, ValueError) as e:
            return None, f"{self._rel(path)}: not a batch checkpoint ({e!r})"
        files = tuple(dict(f) for f in extra.get("unit", []))
        by_kind = {f.get("kind"): f for f in files}
        learner = self._learner_file(g, b, chunk)
        if "learner" in by_kind:
            rec = by_kind["learner"]
            learner = self.root / rec["file"]
            data = learner.read_bytes() if learner.is_file() else None
            why = checkpoint.check_record(self.root, rec, data)
        else:  # a record written before units were recorded: its learner file must exist
            why = None if learner.is_file() else "missing"
        if why is not None:
            return None, f"{self._rel(learner)} (of {self._rel(path)}): {why}"
        return Unit(path, chunk, learner, by_kind.get("replay"), files), None

    def resume_point(self, g: int, b: int) -> Unit | None:
        """The newest whole unit of batch ``b`` of group ``g`` (None: start from scratch).

        A damaged newest record is deleted (only its files are kept until pruned), so the
        next commit cannot rotate it into the fallback's place; one line on stderr says what
        was found and done.
        """
        if (g, b) in self._units:
            return self._units[(g, b)]
        newest, prev = self._ckpt(g, b), self._prev(g, b)
        unit, why = self._verify(g, b, newest)
        if unit is None and (newest.exists() or prev.exists()):
            unit, why_prev = self._verify(g, b, prev) if prev.exists() else (None, None)
            where = f"group {g} batch {b}"
            if unit is not None:
                done = f"{where} resumes from {self._rel(prev)} (chunk {unit.chunk})"
            else:
                done = f"{where} restarts from scratch" + (f" ({why_prev})" if why_prev else "")
            if newest.exists() and self.writer:
                checkpoint.remove_file(newest)
                done += f"; {self._rel(newest)} removed"
            _say(f"{why}; {done}")
            fallback = None  # the previous unit is in use: nothing older is kept
        else:
            fallback = self._verify(g, b, prev)[0] if unit is not None else None
        self._units[(g, b)], self._fallbacks[(g, b)] = unit, fallback
        if unit is not None:  # files of a unit cut short, or of a prune cut short, go now
            self.prune(g, b)
        return unit

    def chunks_done(self, g: int, b: int) -> int:
        """Chunks completed by batch ``b`` of group ``g`` according to its newest whole unit."""
        unit = self.resume_point(g, b)
        return unit.chunk if unit is not None else 0

    def _require(self, g: int, b: int) -> Unit:
        unit = self.resume_point(g, b)
        if unit is None:
            raise FileNotFoundError(f"{self._rel(self._ckpt(g, b))}: no whole checkpoint unit")
        return unit

    def save_bulk(self, g: int, b: int, bulk: Any, chunk: int) -> dict[str, Any] | None:
        """Write the replay buffers of a batch after ``chunk`` chunks; return its file record
        for the commit (None on processes that do not write)."""
        if not self.writer:
            return None
        path = self._bulk(g, b, chunk)
        data = checkpoint.tree_to_bytes(bulk, {"chunk": chunk})
        checkpoint.atomic_write_bytes(path, data)
        return {"kind": "replay", **checkpoint.file_record(path, data, self.root)}

    def save_learner(self, g: int, b: int, chunk: int, state: Any, runs) -> dict[str, Any] | None:
        """Write the learner state of the batch's real (unpadded) runs after ``chunk`` chunks;
        return its file record for the commit (None on processes that do not write)."""
        if not self.writer:
            return None
        state = jax.tree.map(lambda x: x[: len(runs)], state)
        path = self._learner_file(g, b, chunk)
        data = checkpoint.tree_to_bytes(state, {"chunk": chunk, "runs": [list(r) for r in runs]})
        checkpoint.atomic_write_bytes(path, data)
        return {"kind": "learner", **checkpoint.file_record(path, data, self.root)}

    def save_batch(
        self, g: int, b: int, carry: Any, metrics: dict, chunk: int, runs, files=()
    ) -> None:
        """Commit a unit: keep the current record as the fallback, then write the new one
        (carry, metrics so far and the ``files`` records of :meth:`save_learner` /
        :meth:`save_bulk`)."""
        files = tuple(f for f in files if f is not None)
        if self.writer:
            newest = self._ckpt(g, b)
            if newest.exists():
                checkpoint.replace_file(newest, self._prev(g, b))
            extra = {
                "chunk": chunk,
                "runs": [list(r) for r in runs],
                "metrics": metrics,
                "unit": [dict(f) for f in files],
            }
            checkpoint.save_tree(newest, carry, extra)
        previous = self._units.get((g, b))
        self._units[(g, b)] = Unit(
            self._ckpt(g, b),
            chunk,
            self._learner_file(g, b, chunk),
            next((f for f in files if f["kind"] == "replay"), None),
            files,
        )
        self._fallbacks[(g, b)] = previous

    def prune(self, g: int, b: int) -> None:
        """Delete batch ``b``'s files that neither its newest nor its previous unit needs (the
        previous unit's replay excepted, see the module docstring)."""
        if not self.writer:
            return
        newest = self._units.get((g, b))
        prev = self._fallbacks.get((g, b))
        keep = {u.learner for u in (newest, prev) if u is not None}
        if newest is not None and newest.replay is not None:
            keep.add(self.root / newest.replay["file"])
        if newest is not None and not newest.files:  # a record from before units: its replay
            keep.add(self.root / "ckpt" / f"g{g:03d}_b{b:03d}_replay.msgpack")
        stem = f"g{g:03d}_b{b:03d}"
        old = [
            *(self.root / "learner").glob(f"{stem}_c*.msgpack"),
            *(self.root / "ckpt").glob(f"{stem}_replay*.msgpack"),
        ]
        for path in old:
            if path not in keep:
                checkpoint.remove_file(path)

    def load_batch(self, g: int, b: int, template: Any) -> tuple[Any, dict[str, np.ndarray]]:
        """The carry and metrics of the batch's resume point."""
        carry, extra = checkpoint.load_tree(self._require(g, b).record, template)
        return carry, {k: np.asarray(v) for k, v in extra["metrics"].items()}

    def load_bulk(self, g: int, b: int, template: Any, chunk: int) -> Any | None:
        """The replay buffers saved at exactly ``chunk`` by the resume point's unit, or None
        (none saved, or its file is damaged: said on stderr)."""
        unit = self._require(g, b)
        if unit.chunk != chunk:
            return None
        if unit.replay is None:  # a record from before units: the one replay file, if its chunk
            path = self.root / "ckpt" / f"g{g:03d}_b{b:03d}_replay.msgpack"
            if unit.files or not path.exists():
                return None
            if int(checkpoint.load_extra(path)["chunk"]) != chunk:
                return None
            return checkpoint.load_tree(path, template)[0]
        path = self.root / unit.replay["file"]
        data = path.read_bytes() if path.is_file() else None
        why = checkpoint.check_record(self.root, unit.replay, data)
        if why is None:
            try:
                return checkpoint.load_tree(path, template, data)[0]
            except checkpoint.CheckpointError as e:
                why = e.reason
        _say(
            f"{unit.replay['file']}: {why}; group {g} batch {b} resumes at chunk {chunk} "
            "with its replay restarted empty"
        )
        return None

    def load_learner(self, g: int, b: int, chunk: int, template: Any) -> Any:
        """The learner states of the resume point (saved after ``chunk``), padded back to the
        template's lanes (pad lanes repeat the batch's last real run, as its inputs do)."""
        unit = self.resume_point(g, b)
        path = unit.learner if unit is not None else self._learner_file(g, b, chunk)
        n_real = len(checkpoint.load_extra(path)["runs"])
        sliced = jax.tree.map(
            lambda t: jax.ShapeDtypeStruct((n_real, *t.shape[1:]), t.dtype), template
        )
        state, _ = checkpoint.load_tree(path, sliced)

        def pad(x, t):
            x = np.asarray(x)
            extra = t.shape[0] - x.shape[0]
            return np.concatenate([x, np.repeat(x[-1:], extra, axis=0)]) if extra else x

        return jax.tree.map(pad, state, template)

    # ------------------------------------------------------------------------- results

    def _group_metrics(self, g: int) -> tuple[list[list[int]], dict[str, np.ndarray], int]:
        # (runs, metrics, chunks run); a batch stopped at its budget (sweep.py) repeats its
        # last point up to the longest batch's length
        runs, parts, chunks = [], [], 0
        for path in sorted((self.root / "ckpt").glob(f"g{g:03d}_b???.msgpack")):
            extra = checkpoint.load_extra(path)
            n, chunks = len(extra["runs"]), max(chunks, int(extra["chunk"]))
            runs += [list(r) for r in extra["runs"]]
            parts.append({k: np.asarray(v)[:n] for k, v in extra["metrics"].items()})
        return runs, {k: pad_points([p[k] for p in parts]) for k in parts[0]}, chunks

    def add_phase(self, name: str, seconds: float) -> None:
        """Add ``seconds`` to phase ``name`` of ``timing.json`` (setup, inputs, checkpoint...)."""
        self.phases[name] = self.phases.get(name, 0.0) + seconds

    def write_timing(self) -> None:
        """``timing.json``: the device, seconds per chunk step and per launcher phase.

        Written by every launch, also one with nothing left to run; a resume appends its
        chunks to the earlier launches' and adds its phase seconds to theirs.
        """
        if not self.writer:
            return
        path = self.root / "timing.json"
        chunks, phases, sessions = list(self.timings), dict(self.phases), 1
        if self.resume and path.exists():
            try:
                old = json.loads(path.read_text())
                chunks = list(old.get("chunks", [])) + chunks
                for k, v in old.get("phases", {}).items():
                    phases[k] = phases.get(k, 0.0) + v
                sessions += int(old.get("sessions", 1))
            except (ValueError, TypeError, AttributeError):
                pass  # an unreadable old file: this launch's figures replace it
        doc = {
            "device": str(jax.devices()[0]),
            "sessions": sessions,
            "phases": phases,
            "chunks": chunks,
        }
        checkpoint.atomic_write_bytes(path, json.dumps(doc, indent=1).encode())

    def finish(self, groups, metric: str, trainer, complete: bool, quiet: bool = False):
        """Write metrics, summary and curves of a complete sweep; return its results.

        ``timing.json`` is the caller's to write (:meth:`write_timing`), once its phases are in.
        """
        if not complete:
            if not quiet:
                print(f"stopped early; continue with --resume (run dir {self.root})")
            return SweepResults(self.root, complete=False)
        if self.writer:
            write_metrics(self.root, groups, metric, self._group_metrics)
            res = SweepResults(self.root)
            refs = []  # the levels the groups' trainers (presets) and tasks declare
            for g in groups:
                refs += [r for r in reference_levels(g.trainer, metric) if r not in refs]
            write_summary(self.root, res, metric, refs)
        res = SweepResults(self.root)
        if not quiet:
            print(res.table())
        return res
