"""Batch conversion: the index, incremental runs, faults, kill and rerun, relod, Dask.

Everything runs for real: worker subprocesses with their limits, the CLI as
a subprocess killed with SIGKILL, a ``dask scheduler`` and ``dask worker``
started on 127.0.0.1. Models are generated (elliptic cylinders, the example
figure, a line (no surface), garbage); the corpus test skips without the corpus.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_valid, corpus_or_skip, elliptic_cylinder, write_obj

from gltf_thumbs.batch import coordinator as batch
from gltf_thumbs.batch.index import Index, Row
from gltf_thumbs.batch.worker import _STAGE_HOOKS, convert_job
from gltf_thumbs.errors import InputError
from gltf_thumbs.gltf.glb import read_glb
from gltf_thumbs.options import Options

TESTS = Path(__file__).resolve().parent
CLI = [sys.executable, "-m", "gltf_thumbs.cli"]
STAGES = {"load", "decompose", "describe", "approximate", "geometry", "write", "total"}


# ---- generated libraries ----------------------------------------------------------


def _cylinder(path: Path, a: float, b: float, length: float) -> Path:
    v, f = elliptic_cylinder(a, b, length, n_around=32, n_along=12)
    return write_obj(path, v, f)


def make_library(root: Path, n_good: int = 6, figure: Path | None = None) -> Path:
    """root/{a,b/c}/cyl*.obj, a line (no surface), a garbage file; returns root."""
    for i in range(n_good):
        sub = root / ("a" if i % 2 else "b/c")
        sub.mkdir(parents=True, exist_ok=True)
        _cylinder(sub / f"cyl{i}.obj", 0.2 + 0.05 * i, 0.15 + 0.02 * i, 1.0 + 0.3 * i)
    if figure is not None:
        (root / "figure.obj").write_bytes(figure.read_bytes())
    line = root / "bad" / "line.obj"
    line.parent.mkdir(parents=True, exist_ok=True)
    write_obj(line, np.array([[0, 0, 0], [1, 1, 0], [2, 2, 0], [3, 3, 0]], float),
              np.array([[0, 1, 2], [0, 2, 3]]))  # fmt: skip
    (root / "bad" / "garbage.off").write_bytes(b"OFF\nthis is not a mesh\n")
    (root / "notes.txt").write_text("not a model")
    return root


def tree(out: Path) -> dict[str, str]:
    """Every file under out (but the index and lock) -> sha256."""
    return {p.relative_to(out).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(out.rglob("*")) if p.is_file()
            and not p.name.startswith(("index.sqlite", ".gltf-thumbs.lock"))}  # fmt: skip


def snapshot(out: Path) -> dict:
    with Index(out) as index:
        return index.snapshot()


@pytest.fixture(scope="module")
def library(tmp_path_factory, figure_obj) -> Path:
    return make_library(tmp_path_factory.mktemp("lib"), figure=figure_obj)


# ---- pieces ------------------------------------------------------------------------


def test_extensions_are_the_formats_load_reads():
    from gltf_thumbs.stages.load import FORMATS

    assert set(batch.EXTENSIONS) == set(FORMATS)


@pytest.mark.parametrize("args", [("7,20,50", False, None, None, "default", None),
                                  ("50, 7,7", True, 8, "1,0,0", "paper", True),
                                  ("3", False, 3, "0.2,0.3,0.5", None, False)])  # fmt: skip
def test_batch_options_equal_cli_options(args):
    from gltf_thumbs.cli.app import build_options as cli_build
    from gltf_thumbs.cli.batch import build_options

    assert build_options(*args) == cli_build(*args)


@pytest.mark.parametrize("args", [("7,x", False, 12, None), ("0", False, 12, None),
                                  ("70000", False, 12, None), ("7", False, 2, None),
                                  ("7", False, 12, "1,2"), ("7", False, None, None, "nope")])  # fmt: skip
def test_batch_options_refuse_what_cli_refuses(args):
    from gltf_thumbs.cli.app import build_options as cli_build
    from gltf_thumbs.cli.batch import build_options

    with pytest.raises(InputError) as ours:
        build_options(*args)
    with pytest.raises(InputError) as theirs:
        cli_build(*args)
    assert str(ours.value) == str(theirs.value)


def test_settings_roundtrip_and_hash():
    opts = Options(lods=(5, 9))
    d = batch.settings_dict(opts, render=False)
    assert batch.options_from_dict(d["options"]) == opts
    assert batch.settings_hash(d) == batch.settings_hash(
        batch.settings_dict(Options(lods=(5, 9)), False)
    )
    assert batch.settings_hash(d) != batch.settings_hash(batch.settings_dict(opts, render=True))
    assert batch.settings_hash(d) != batch.settings_hash(
        batch.settings_dict(Options(lods=(5, 10)), False)
    )
    # a library converted under another descriptor layout is converted again
    from gltf_thumbs.options import DESCRIPTOR_VERSION

    assert d["descriptor"] == DESCRIPTOR_VERSION


# ---- the incremental skip rule -----------------------------------------------------


def _row(**changes) -> Row:
    values = dict(id=1, source="m.obj", source_bytes=8, source_mtime_ns=5, source_sha256="abc",
                  settings="s1", status="done", glb="m.glb", error_kind=None)  # fmt: skip
    return Row(**{**values, **changes})


def test_skip_rule_done_needs_same_source_settings_and_its_glb(tmp_path):
    (tmp_path / "m.glb").write_bytes(b"glb")
    assert batch.skip_rule(_row(), "abc", "s1", tmp_path) == "done"
    assert batch.skip_rule(_row(), "abd", "s1", tmp_path) is None  # other content
    assert batch.skip_rule(_row(), "abc", "s2", tmp_path) is None  # other settings
    assert batch.skip_rule(_row(glb=None), "abc", "s1", tmp_path) is None
    (tmp_path / "m.glb").unlink()  # the output was deleted: convert again
    assert batch.skip_rule(_row(), "abc", "s1", tmp_path) is None


@pytest.mark.parametrize("kind,final", [("input", True), ("timeout", True), ("memory", True),
                                        ("crash", False), ("bug", False), ("render", False)])  # fmt: skip
def test_skip_rule_failures_a_rerun_would_repeat(tmp_path, kind, final):
    old = _row(status="failed", glb=None, error_kind=kind)
    assert batch.skip_rule(old, "abc", "s1", tmp_path) == ("failed" if final else None)
    assert batch.skip_rule(old, "abc", "s1", tmp_path, retry_failed=True) is None
    assert batch.skip_rule(old, "abd", "s1", tmp_path) is None  # the source changed
    assert batch.skip_rule(old, "abc", "s2", tmp_path) is None  # the settings changed


def test_plan_reads_a_source_again_only_when_its_stat_changed(tmp_path):
    src, out = tmp_path / "src", tmp_path / "out"
    src.mkdir(), out.mkdir()
    model = src / "m.obj"
    model.write_text("v 0 0 0\n")
    (out / "m.glb").write_bytes(b"glb")
    root, sources = batch.discover(src, out)
    settings = batch.settings_dict(Options(), False)
    digest = batch.settings_hash(settings)
    st = model.stat()
    with Index(out) as index:
        index.add_settings(digest, settings)
        run = index.start_run("batch", str(root), digest, "local", 1, 1)
        index.record(run, {"source": "m.obj", "source_path": str(model), "source_bytes": st.st_size,
                           "source_mtime_ns": st.st_mtime_ns, "settings": digest, "status": "done",
                           "source_sha256": batch.file_sha256(model), "glb": "m.glb"}, {}, [], [])  # fmt: skip

        def plan(force=False, rehash=False):
            summary = batch.Summary(total=1)
            jobs = batch._plan_batch(index, sources, out, settings, False, summary, force, False,
                                     rehash)  # fmt: skip
            return [p["source"] for p, _ in jobs], summary.skipped

        assert plan() == ([], 1)
        assert plan(force=True) == ([str(model)], 0)
        # other bytes of the same size under the same mtime: not read, unless rehash
        model.write_text("v 1 0 0\n")
        os.utime(model, ns=(st.st_atime_ns, st.st_mtime_ns))
        assert plan() == ([], 1)
        assert plan(rehash=True) == ([str(model)], 0)
        # the old bytes, touched: read again, the same hash, skipped; the new stat is kept
        model.write_text("v 0 0 0\n")
        os.utime(model, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
        assert plan() == ([], 1)
        assert index.rows()["m.obj"].source_mtime_ns == st.st_mtime_ns + 10**9


def test_relod_plan_takes_the_lod_options_and_keeps_the_stored_rest(tmp_path):
    from gltf_thumbs.options import DescribeOptions, InstancedOptions

    stored = dataclasses.replace(Options(), describe=DescribeOptions(n_slices=200))
    settings = batch.settings_dict(stored, False)
    digest = batch.settings_hash(settings)
    with Index(tmp_path) as index:
        index.add_settings(digest, settings)
        run = index.start_run("batch", str(tmp_path), digest, "local", 1, 1)
        index.record(run, {"source": "m.obj", "source_path": "/src/m.obj", "settings": digest,
                           "status": "done", "glb": "m.glb"}, {}, [], [])  # fmt: skip
        new = dataclasses.replace(Options(lods=(5,)), instanced=InstancedOptions(enabled=True))
        jobs, new_settings = batch._plan_relod(index, tmp_path, new, None)
    ((payload, row),) = jobs
    relod = batch.options_from_dict(payload["options"])
    assert relod.lods == (5,) and relod.instanced.enabled  # the flags given to relod
    assert relod.describe.n_slices == 200  # baked into the stored parts descriptor
    assert row["source_path"] == "/src/m.obj" and list(new_settings) == [row["settings"]]


def test_discover_folder_and_list(tmp_path, library):
    root, sources = batch.discover(library)
    rels = [s.rel for s in sources]
    assert rels == sorted(rels) and "notes.txt" not in rels and "figure.obj" in rels
    assert {s.base for s in sources} >= {"a/cyl1", "b/c/cyl0", "bad/line"}
    # a list file: relative to its folder, comments and blanks ignored; stems that clash keep extensions
    (tmp_path / "m").mkdir()
    for name in ("x.obj", "x.off"):
        (tmp_path / "m" / name).write_text("")
    listing = tmp_path / "list.txt"
    listing.write_text(f"# models\nm/x.obj\n\n{tmp_path / 'm' / 'x.off'}\n")
    root, sources = batch.discover(listing)
    assert root == (tmp_path / "m").resolve()
    assert [(s.rel, s.base) for s in sources] == [("x.obj", "x.obj"), ("x.off", "x.off")]
    with pytest.raises(InputError, match="no such folder"):
        batch.discover(tmp_path / "nothing")


# ---- the batch ---------------------------------------------------------------------


@pytest.mark.slow
def test_batch_index_and_incremental(tmp_path, library):
    out = tmp_path / "out"
    first = batch.run_batch(library, out, Options(), workers=2)
    assert (first.total, first.converted, first.failed, first.skipped) == (9, 7, 2, 0)
    with Index(out) as index:
        db = index.db
        rows = {
            r[0]: r[1:]
            for r in db.execute("SELECT source, status, error_kind, error, glb FROM models")
        }
        assert rows["bad/line.obj"][:2] == ("failed", "input")
        assert "no surface" in rows["bad/line.obj"][2]
        assert rows["bad/garbage.off"][:2] == ("failed", "input")
        assert rows["a/cyl1.obj"] == ("done", None, None, "a/cyl1.glb")
        assert rows["figure.obj"][0] == "done"
        for mid, glb in db.execute("SELECT id, glb FROM models WHERE status='done'").fetchall():
            stages = {
                r[0] for r in db.execute("SELECT stage FROM stage_times WHERE model=?", (mid,))
            }
            assert stages == STAGES
            budgets = [
                r[0]
                for r in db.execute("SELECT budget FROM lods WHERE model=? ORDER BY budget", (mid,))
            ]
            assert budgets == [7, 20, 50]
            files = dict(
                db.execute("SELECT path, bytes FROM files WHERE model=?", (mid,)).fetchall()
            )
            assert files == {glb: (out / glb).stat().st_size}
            contents = read_glb(out / glb)
            assert [t.budget for t in contents.thumbnails] == [7, 20, 50]
            sha = db.execute("SELECT source_sha256 FROM models WHERE id=?", (mid,)).fetchone()[0]
            assert contents.source["sha256"] == sha
        assert db.execute("SELECT count(*) FROM runs WHERE status='finished'").fetchone()[0] == 1
    assert set(tree(out)) == {r[3] for r in rows.values() if r[3]}  # nothing else written
    assert_valid(out / "figure.glb", out / "b/c/cyl0.glb")

    again = batch.run_batch(library, out, Options(), workers=2)
    assert (again.converted, again.skipped, again.skipped_failed, again.failed) == (0, 9, 2, 0)
    listing = tmp_path / "one.txt"  # a smaller source over the same OUT: the rest is kept
    listing.write_text(f"{library / 'a/cyl1.obj'}\n{library / 'b/c/cyl0.obj'}\n")
    part = batch.run_batch(listing, out, Options())
    assert (part.total, part.gone) == (2, 7)
    before = snapshot(out)
    # same content, new mtime: hashed again, still skipped
    os.utime(library / "a/cyl1.obj", ns=(time.time_ns(), time.time_ns()))
    assert batch.run_batch(library, out, Options(), workers=1).converted == 0
    # new content: only that model
    src = library / "a" / "cyl3.obj"
    saved = src.read_bytes()
    try:
        _cylinder(src, 0.3, 0.1, 2.0)
        third = batch.run_batch(library, out, Options(), workers=1)
        assert (third.converted, third.skipped) == (1, 8)
        assert snapshot(out)["a/cyl3.obj"]["source_sha256"] != before["a/cyl3.obj"]["source_sha256"]
    finally:
        src.write_bytes(saved)
    # a deleted output is made again; new settings convert everything
    (out / "a/cyl1.glb").unlink()
    assert batch.run_batch(library, out, Options(), workers=1).converted == 2  # cyl1 + cyl3 back
    assert snapshot(out) == before
    fourth = batch.run_batch(library, out, Options(lods=(4, 9)), workers=2, retry_failed=True)
    assert (fourth.converted, fourth.failed) == (7, 2)


@pytest.mark.slow
def test_cli_summary_exit_codes_and_list_file(tmp_path, library):
    out = tmp_path / "out"
    run = subprocess.run([*CLI, "batch", str(library), "-o", str(out), "-j", "2", "--lods", "5,15"],
                         capture_output=True, text=True, timeout=180)  # fmt: skip
    assert run.returncode == 1, run.stderr  # some models failed
    assert "failed: bad/line.obj: " in run.stderr and "Traceback" not in run.stderr
    assert "converted 7, skipped 0, failed 2 of 9 models" in run.stdout
    run = subprocess.run([*CLI, "batch", str(library), "-o", str(out), "--lods", "5,15"],
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert run.returncode == 0 and "9 models, 0 to convert, 9 up to date" in run.stderr
    assert "skipped 9 (2 failed before" in run.stdout
    # a list file with a missing model
    listing = tmp_path / "list.txt"
    listing.write_text(f"{library / 'a/cyl1.obj'}\n{library / 'a/missing.obj'}\n")
    run = subprocess.run([*CLI, "batch", str(listing), "-o", str(tmp_path / "l")],
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert run.returncode == 1 and "failed: missing.obj: cannot read: No such file" in run.stderr
    assert (tmp_path / "l" / "cyl1.glb").is_file()
    bad = subprocess.run([*CLI, "batch", str(tmp_path / "nope"), "-o", str(tmp_path / "x")],
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert bad.returncode == 2 and bad.stderr.strip().endswith("no such folder or list file")
    assert not (tmp_path / "x").exists()


def test_a_second_batch_on_the_same_folder_is_refused(tmp_path, library):
    lock = batch._Lock(tmp_path / "out")
    try:
        with pytest.raises(InputError, match="another gltf-thumbs batch"):
            batch.run_batch(library, tmp_path / "out", Options())
    finally:
        lock.release()


@pytest.mark.slow
def test_kill_halfway_then_rerun_equals_an_uninterrupted_run(tmp_path, figure_obj):
    src = make_library(tmp_path / "src", n_good=10, figure=figure_obj)
    whole = tmp_path / "whole"
    batch.run_batch(src, whole, Options(), workers=1)
    out = tmp_path / "out"
    proc = subprocess.Popen([*CLI, "batch", str(src), "-o", str(out), "-j", "1", "-q"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip
    done = 0
    deadline = time.monotonic() + 120
    while done < 4 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
        try:
            with sqlite3.connect(out / "index.sqlite", timeout=5) as db:
                done = db.execute("SELECT count(*) FROM models").fetchone()[0]
        except sqlite3.OperationalError:
            pass
    assert proc.poll() is None, "the batch ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    # what finished is there and whole; what did not finish has no final file
    snap = snapshot(out)
    assert 4 <= len(snap) < 13
    for row in snap.values():
        for path, _, size in row["files"]:
            assert (out / path).stat().st_size == size
    for p in out.rglob("*.glb"):
        read_glb(p)
    workers = {int(w.split(":")[1]) for (w,) in sqlite3.connect(out / "index.sqlite").execute(
        "SELECT worker FROM models")}  # fmt: skip
    time.sleep(0.5)
    for pid in workers:  # the worker died with its parent
        assert (
            not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text()
        )
    rerun = batch.run_batch(src, out, Options(), workers=2)
    assert rerun.skipped >= 4 and rerun.converted + rerun.failed + rerun.skipped == 13
    assert snapshot(out) == snapshot(whole)
    assert tree(out) == tree(whole)  # same files, same bytes, no temp files left


# ---- faults ------------------------------------------------------------------------


def faulty_job(payload: dict) -> dict:
    """convert_job, except for models named to hang, crash or eat memory."""
    name = Path(payload["source"]).stem
    if name == "hang":
        from gltf_thumbs import pipeline

        pipeline.load_mesh(payload["source"])  # reports stage 'load' to the parent, then hangs
        time.sleep(3600)
    if name == "crash":
        os.kill(os.getpid(), signal.SIGSEGV)
    if name == "hog":
        np.ones(2**31, dtype=np.uint8)  # 2 GiB under a 1 GiB limit
    return convert_job(payload)


@pytest.mark.slow
def test_faults_stay_local(tmp_path, monkeypatch):
    src = tmp_path / "src"
    src.mkdir()
    for i, name in enumerate(["ok0", "hang", "crash", "hog", "ok1", "ok2"]):
        _cylinder(src / f"{name}.obj", 0.2 + 0.01 * i, 0.2, 1.0)
    monkeypatch.setenv("PYTHONPATH", str(TESTS))
    t0 = time.perf_counter()
    summary = batch.run_batch(src, tmp_path / "out", Options(), workers=2, time_limit=10,
                              memory_limit=1 << 30, job="test_batch:faulty_job")  # fmt: skip
    assert time.perf_counter() - t0 < 60
    assert (summary.converted, summary.failed) == (3, 3)
    with Index(tmp_path / "out") as index:
        rows = {
            r[0]: r[1:]
            for r in index.db.execute("SELECT source, status, error_kind, error FROM models")
        }
    assert rows["hang.obj"][:2] == ("failed", "timeout")
    assert rows["hang.obj"][2] == "timed out after 10 s in stage load"
    assert rows["crash.obj"][:2] == ("failed", "crash") and "SIGSEGV" in rows["crash.obj"][2]
    assert rows["hog.obj"][:2] == ("failed", "memory") and "1.0 GiB" in rows["hog.obj"][2]
    assert all(rows[f"ok{i}.obj"][0] == "done" for i in range(3))
    # a rerun skips what would fail the same way (timeout, memory) and retries the crash
    again = batch.run_batch(src, tmp_path / "out", Options(), workers=2, time_limit=10,
                            memory_limit=1 << 30, job="test_batch:faulty_job")  # fmt: skip
    assert (again.skipped, again.skipped_failed, again.failed) == (5, 2, 1)


@pytest.mark.slow
@pytest.mark.gl
def test_render_writes_fallbacks_next_to_the_glb(tmp_path):
    src = tmp_path / "src"
    (src / "sub").mkdir(parents=True)
    _cylinder(src / "sub" / "cyl.obj", 0.3, 0.2, 1.5)
    out = tmp_path / "out"
    summary = batch.run_batch(src, out, Options(lods=(3, 8)), render=True, workers=1)
    assert (summary.converted, summary.failed) == (1, 0), summary.failures
    with Index(out) as index:
        kinds = dict(index.db.execute("SELECT path, kind FROM files").fetchall())
        stages = {r[0] for r in index.db.execute("SELECT stage FROM stage_times")}
    assert "render" in stages
    assert kinds["sub/cyl.glb"] == "glb"
    assert kinds["sub/cyl.render/poster.png"] == "poster"
    assert kinds["sub/cyl.render/contact.png"] == "contact"
    assert kinds["sub/cyl.render/turntable.webp"] == "animation"
    assert sum(k == "frame" for k in kinds.values()) == 2 * 12  # both LODs, 12 views
    assert set(tree(out)) == set(kinds)
    from PIL import Image

    with Image.open(out / "sub/cyl.render/poster.png") as im:
        pixels = np.asarray(im.convert("L"))
    assert pixels.min() < 200  # something was drawn on the white background
    # without --render the renders are settings of their own: a rerun converts again
    # and removes the renders the new row does not list
    again = batch.run_batch(src, out, Options(lods=(3, 8)), workers=1)
    assert again.converted == 1 and not (out / "sub/cyl.render").exists()


@pytest.mark.slow
def test_a_real_conversion_over_the_time_limit_is_killed(tmp_path, figure_obj):
    src = tmp_path / "src"
    src.mkdir()
    (src / "figure.obj").write_bytes(figure_obj.read_bytes())
    _cylinder(src / "small.obj", 0.2, 0.1, 1.0)
    t0 = time.perf_counter()
    summary = batch.run_batch(src, tmp_path / "out", Options(), workers=1, time_limit=0.05)
    assert time.perf_counter() - t0 < 30
    with Index(tmp_path / "out") as index:
        kind, error = index.db.execute(
            "SELECT error_kind, error FROM models WHERE source='figure.obj'"
        ).fetchone()
    assert kind == "timeout" and error.startswith("timed out after 0.05 s in stage "), error
    assert error.split()[-1] in set(_STAGE_HOOKS.values())
    assert not list((tmp_path / "out").rglob("figure*"))
    assert summary.failed >= 1


# ---- relod -------------------------------------------------------------------------


@pytest.mark.slow
def test_relod_regenerates_the_library(tmp_path, library):
    out = tmp_path / "out"
    batch.run_batch(library, out, Options(), workers=2)
    before = snapshot(out)
    summary = batch.run_relod(out, Options(lods=(4, 12)), workers=2)
    assert (summary.converted, summary.failed) == (7, 0)
    after = snapshot(out)
    for source, row in after.items():
        if row["status"] != "done":
            assert row == before[source]  # failed rows untouched
            continue
        assert [lod[0] for lod in row["lods"]] == [4, 12]
        assert [t.budget for t in read_glb(out / row["glb"]).thumbnails] == [4, 12]
        assert row["source_sha256"] == before[source]["source_sha256"]
        assert row["stages"] == sorted(STAGES | {"regenerate"})
    # the same LODs as a fresh batch with those settings, which therefore has nothing to do.
    # Not always the same bytes: regenerate can differ from convert in the last bit of
    # a float32 position (the descriptor read from the file vs. the one in memory)
    fresh = tmp_path / "fresh"
    batch.run_batch(library, fresh, Options(lods=(4, 12)), workers=2)
    for source, row in snapshot(fresh).items():
        mine = after[source]
        if row["status"] != "done":
            continue  # relod leaves failed rows (and their settings) as they were
        assert (mine["status"], mine["glb"], mine["glb_bytes"], mine["settings"]) == (
            row["status"], row["glb"], row["glb_bytes"], row["settings"])  # fmt: skip
        for a, b in zip(mine["lods"], row["lods"], strict=True):
            assert a[:4] == b[:4] and a[4] == pytest.approx(b[4], rel=1e-5)
    assert set(tree(out)) == set(tree(fresh))
    assert (
        batch.run_batch(library, out, Options(lods=(4, 12))).converted == 0
    )  # (the 2 failed: again)
    run = subprocess.run([*CLI, "relod", str(tmp_path / "nothing"), "--lods", "5"],
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert run.returncode == 2 and "not a library written by `gltf-thumbs batch`" in run.stderr


# ---- Dask on loopback --------------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_dask_cluster_on_loopback(tmp_path, library):
    bindir = Path(sys.executable).parent
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ)  # default dask settings, as a studio would start them
    logs = open(tmp_path / "dask.log", "w")
    scheduler = subprocess.Popen([bindir / "dask", "scheduler", "--host", "127.0.0.1", "--port",
                                  str(port), "--no-dashboard"], stdout=logs, stderr=logs, env=env)  # fmt: skip
    worker = subprocess.Popen([bindir / "dask", "worker", address, "--nworkers", "2", "--nthreads", "1",
                               "--host", "127.0.0.1", "--no-dashboard", "--memory-limit", "0"],
                              stdout=logs, stderr=logs, env=env)  # fmt: skip
    try:
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
            dask_pids = set(client.run(os.getpid).values())
        out = tmp_path / "out"
        run = subprocess.run([*CLI, "batch", str(library), "-o", str(out), "--scheduler", address],
                             capture_output=True, text=True, timeout=180)  # fmt: skip
        assert run.returncode == 1, run.stderr  # the two bad models
        assert "converted 7, skipped 0, failed 2 of 9 models" in run.stdout
        with Index(out) as index:
            engine = index.db.execute("SELECT engine, workers FROM runs").fetchall()
            workers = [
                w for (w,) in index.db.execute("SELECT worker FROM models WHERE status='done'")
            ]
        assert engine == [(f"dask {address}", 2)]
        pids = {int(w.split(":")[1]) for w in workers}
        assert os.getpid() not in pids and not pids & dask_pids  # in children of the dask workers
        # the same index and files as the local engine
        local = tmp_path / "local"
        batch.run_batch(library, local, Options(), workers=2)
        assert snapshot(out) == snapshot(local)
        assert tree(out) == tree(local)
        run = subprocess.run([*CLI, "relod", str(out), "--lods", "6", "--scheduler", address],
                             capture_output=True, text=True, timeout=120)  # fmt: skip
        assert run.returncode == 0, run.stderr
        assert all(r["lods"][0][0] == 6 for r in snapshot(out).values() if r["status"] == "done")
    finally:
        for p in (worker, scheduler):
            p.terminate()
        for p in (worker, scheduler):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        logs.close()


# ---- the corpus --------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.corpus
def test_corpus_sample_converts_the_flat_model(tmp_path):
    corpus = corpus_or_skip()
    listing = tmp_path / "list.txt"
    listing.write_text(
        "\n".join(str(corpus / p) for p in ("misc/woody.obj", "misc/spot.obj", "psb/off/1.off"))
    )
    summary = batch.run_batch(listing, tmp_path / "out", Options(), workers=2)
    assert (summary.converted, summary.failed) == (3, 0)
    with Index(tmp_path / "out") as index:
        rows = {r[0]: r[1:] for r in index.db.execute("SELECT source, status, error FROM models")}
    assert rows["misc/woody.obj"] == ("done", None)  # flat: a slab now
    assert rows["psb/off/1.off"][0] == rows["misc/spot.obj"][0] == "done"
