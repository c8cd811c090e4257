"""Corpus mode: every model of ../shared/corpus converts or fails with a clear reason.

Skipped (with the reason) where the corpus is absent. Every glb written is
checked by the Khronos validator in one run.
"""

from __future__ import annotations

import pytest
from helpers import CORPUS, corpus_index, validate

from gltf_thumbs.errors import InputError
from gltf_thumbs.pipeline import convert

pytestmark = [pytest.mark.corpus, pytest.mark.slow]

# models that are truly unusable, and the reason they must give (none: the flat
# misc/woody.obj is a slab since flat models are thickened)
UNUSABLE: dict[str, str] = {}


def test_whole_corpus_converts_and_validates(tmp_path):
    entries = corpus_index()
    written, failures = [], {}
    for e in entries:
        out = tmp_path / (e["path"].replace("/", "_") + ".glb")
        try:
            r = convert(CORPUS / e["path"], out, lods="7,20,50")
        except InputError as exc:
            failures[e["path"]] = exc.reason
            assert not out.exists()
            continue
        assert [
            len(t.cylinders) <= max(t.budget, len(t.parts_kept)) for t in r.geometry.thumbnails
        ] == [True] * 3
        written.append(out)
    assert set(failures) == set(UNUSABLE), failures
    for path, word in UNUSABLE.items():
        assert word in failures[path]
    bad = [r for r in validate(*written) if r["errors"] or r["warnings"]]
    assert not bad, bad[:3]


@pytest.mark.parametrize("name", ["misc/truck.obj", "misc/teapot.obj", "misc/ogre.obj"])
@pytest.mark.gl
def test_hard_models_render_their_pieces(name, tmp_path):
    path = CORPUS / name
    if not path.is_file():
        pytest.skip(f"corpus model {path} not found")
    r = convert(path, tmp_path / "m.glb")
    assert len(r.descriptor.parts) >= 2
